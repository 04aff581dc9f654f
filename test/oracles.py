"""Independent expected values shared by tests."""

import numpy as np

from conn_maint.core import graph


def lambda2_gradient_fd(p, radio_range, s2, h=1e-6):
    """d lambda2 / d p by central differences of the eigenvalue itself (no Fiedler-vector
    formula)."""
    out = np.zeros_like(p)
    for i in range(p.shape[0]):
        for k in range(2):
            dp = np.zeros_like(p)
            dp[i, k] = h
            up = graph.lambda2(graph.weights(p + dp, radio_range, s2))
            down = graph.lambda2(graph.weights(p - dp, radio_range, s2))
            out[i, k] = (up - down) / (2 * h)
    return out


def write_foreign_mcap(path):
    """A valid MCAP file that is not a conn_maint recording (no metadata of ours)."""
    from mcap.writer import Writer

    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start()
        w.finish()
    return path
