"""The whole team's law at one instant, through the package's own law, for tests that check its
values."""

from types import SimpleNamespace

import numpy as np

from conn_maint.core import law


def team_law(cfg, p, nu, z, w, offsets, nu_recv=None, usable=None, obstacles=None, uf=None):
    """The law for every robot of a team, as named arrays (u_c, u_f, u_d, velocity, lam, rates)."""
    n = len(p)
    prm = law.LawParams.from_config(cfg)
    uf = np.zeros((n, 2)) if uf is None else uf
    out = law.team_law(prm, p, nu, z, w, uf, offsets, nu_recv, usable, obstacles)
    return SimpleNamespace(
        lam_est=out[:, law.LAM],
        nu_dot=out[:, law.NU_DOT],
        z_dot=out[:, [law.Z1_DOT, law.Z2_DOT]],
        w_dot=out[:, [law.W1_DOT, law.W2_DOT]],
        u_c=out[:, [law.UC_X, law.UC_Y]],
        uf=out[:, [law.UF_X, law.UF_Y]],
        u_d=out[:, [law.UD_X, law.UD_Y]],
        velocity=out[:, [law.V_X, law.V_Y]],
    )
