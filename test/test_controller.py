"""The composed law gives the same answer called for one robot (as a robot node will) as for the team."""

import numpy as np
import pytest

from conn_maint.core import config, control, controller, graph, scenario


@pytest.mark.parametrize("lowpass", [True, False])
def test_row_call_equals_full_team_call(lowpass):
    cfg = config.load(None, {"control.lowpass": lowpass, "formation.radius": 6.0})
    prm = controller.LawParams.from_config(cfg)
    sc = scenario.generate(cfg, 3)
    rng = np.random.default_rng(0)
    p = sc.positions * 1.6 + [9.0, 0.0]  # some links out of range, some obstacles near
    nu, z, w = (
        rng.normal(size=5),
        rng.normal(size=(5, 2)) * 0.3 + [0, 0.8],
        rng.normal(size=(5, 2)),
    )
    recv = np.broadcast_to(nu[None, :], (5, 5)) + rng.normal(size=(5, 5)) * 0.2
    usable = rng.uniform(size=(5, 5)) > 0.2
    uf = rng.normal(size=(5, 2))
    full = controller.law(
        prm, p, p, nu, z, w, recv, usable, z, w, sc.offsets, sc.offsets, sc.obstacles, uf
    )
    a = graph.weights(p, cfg.radio.range, cfg.sigma2)
    assert not a.all()  # the case has missing links
    for i in range(5):
        nb = np.nonzero(a[i])[0]
        sensed = control.obstacle_candidates(
            p[i : i + 1], sc.obstacles, cfg.obstacles.sensing_radius
        )
        row = controller.law(
            prm,
            p[i : i + 1],
            p[nb][None],
            nu[i : i + 1],
            z[i : i + 1],
            w[i : i + 1],
            recv[i : i + 1, nb],
            usable[i : i + 1, nb],
            z[nb][None],
            w[nb][None],
            sc.offsets[i : i + 1],
            sc.offsets[nb][None],
            sensed,
            uf[i : i + 1],
        )
        for name in ("lam_est", "nu_dot", "z_dot", "w_dot", "u_c", "uf", "u_d", "velocity"):
            np.testing.assert_allclose(
                getattr(row, name)[0], getattr(full, name)[i], rtol=0, atol=1e-12, err_msg=name
            )


def test_estimator_full_and_neighbour_forms_agree():
    rng = np.random.default_rng(1)
    w = rng.uniform(size=(3, 4, 4)) * (1 - np.eye(4))
    x = rng.normal(size=(3, 4, 2))
    nb = np.broadcast_to(x[:, None, :, :], (3, 4, 4, 2))
    np.testing.assert_allclose(graph.diff_sum(w, x, x), graph.diff_sum(w, x, nb), atol=1e-13)
