"""The whole team's law at one instant, through the package's own law, for tests that check its values."""

import numpy as np

from conn_maint.core import controller


def team_law(cfg, p, nu, z, w, offsets, nu_recv=None, usable=None, obstacles=None, uf=None):
    """The law for every robot of a team with clean nu (unless ``nu_recv`` is given), no obstacles."""
    n = len(p)
    prm = controller.LawParams.from_config(cfg)
    recv = np.broadcast_to(nu[None, :], (n, n)) if nu_recv is None else nu_recv
    use = np.ones((n, n), bool) if usable is None else usable
    obst = np.zeros((0, 2)) if obstacles is None else obstacles
    return controller.law(
        prm,
        p,
        p,
        nu,
        z,
        w,
        recv,
        use,
        z,
        w,
        offsets,
        offsets,
        obst,
        np.zeros((n, 2)) if uf is None else uf,
    )
