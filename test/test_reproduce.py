"""conn-maint reproduce --quick: the whole study end to end (CI keeps the command working)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from conn_maint.core import config
from conn_maint.studies import stats

REPO = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.timeout(900)


def test_calibrate_quick_fits_and_writes_a_loadable_preset(tmp_path):
    files = dict(
        study=tmp_path / "s.journal", config=tmp_path / "fitted.yaml", doc=tmp_path / "CAL.md"
    )
    cmd = [sys.executable, "-m", "conn_maint.cli.main", "calibrate", "--quick"]
    cmd += ["--preset", str(REPO / "config" / "paper.yaml"), "--study", str(files["study"])]
    cmd += ["--out-config", str(files["config"]), "--out-doc", str(files["doc"])]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=850)
    assert r.returncode == 0, r.stderr[-3000:]
    fitted = config.load(files["config"])  # the paper's law with the fitted values: it loads
    paper = config.load(REPO / "config" / "paper.yaml")
    assert fitted.dt == paper.dt and fitted.control.gain_cap == paper.control.gain_cap
    assert "conn-maint calibrate --quick" in files["doc"].read_text()


def test_reproduce_quick(tmp_path):
    out = tmp_path / "rep"
    cmd = [sys.executable, "-m", "conn_maint.cli.main", "reproduce", "--quick", "--out", str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=850)
    assert r.returncode == 0, r.stderr[-3000:]
    text = (out / "REPRODUCTION.md").read_text()
    section = text.split("## Findings", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("| ") and line[2:3].isdigit()]
    assert [line.split("|")[1].strip() for line in rows] == [str(i) for i in range(1, 8)]
    assert all(line.count("reproduced") >= 5 for line in rows)  # a verdict per preset
    for heading in (
        "## Presets",
        "### The failure threshold",
        "## Deviations from the paper",
        "## What the mitigations buy",
        "## Radios beyond the coin flip",
        "## What radio rate does the algorithm need?",
        "## The readings of the failure model on the round-3 fit",
        "Held out of the fit (predictions of paper_fit)",
        "### The calibration's evidence, per reading",
    ):
        assert heading in text, heading
    for f in (
        "p_disconnect_vs_p_fail.png",
        "radio_rate.png",
        "lambda2_pfail0.2.png",
        "u_c_eta0.5.png",
        "spectrum_u_c.png",
        "grid_reference_heatmap.png",
        "headline_paper.csv",
        "mitigation_stress_summary.csv",
        "headline_paper_fit.csv",
        "readings_paper_fit_summary.csv",
    ):
        assert (out / f).stat().st_size > 0, f
        if f.endswith(".png"):
            assert f"({f})" in text, f
    # rerunning resumes: no table is run again
    r2 = subprocess.run(cmd, capture_output=True, text=True, timeout=850)
    assert r2.returncode == 0 and "runs run now" in r2.stderr
    assert all(
        " 0 runs run now" in line for line in r2.stderr.splitlines() if "runs run now" in line
    )


def test_paired_statistics_against_hand_counts():
    a = [dict(seed=s, diverged=False, connected=c) for s, c in enumerate([1, 0, 0, 1, 0, 1])]
    b = [dict(seed=s, diverged=False, connected=c) for s, c in enumerate([1, 1, 0, 0, 1, 1])]
    pair = stats.paired(a, b)  # splits only in a: seeds 1, 4; only in b: seed 3
    assert (pair.more, pair.fewer, pair.n) == (2, 1, 6)
    assert stats.sign_test(0, 0) == 1.0
    assert stats.sign_test(13, 5) == pytest.approx(0.0963, abs=5e-4)  # 2 P(X <= 5), Bin(18, 1/2)
    assert stats.pattern(b, a) == (2, 6)  # connected in b, split in a: seeds 1 and 4
    curve = [
        (0.0, stats.Proportion(0, 100, 0)),
        (0.1, stats.Proportion(0, 100, 0)),
        (0.2, stats.Proportion(9, 100, 0)),
        (0.3, stats.Proportion(0, 100, 0)),
    ]
    assert stats.tolerated(curve) == 0.1  # 9/100 exceeds the bound of 0/100 (0.037): stop


def test_calibrate_with_an_absurd_budget_is_refused_up_front(tmp_path, reliability):
    cmd = [sys.executable, "-m", "conn_maint.cli.main", "calibrate", "--trials", "1000000000"]
    cmd += ["--seeds", "1000000", "--preset", str(REPO / "config" / "paper.yaml")]
    cmd += ["--study", str(tmp_path / "s.journal"), "--out-config", str(tmp_path / "c.yaml")]
    cmd += ["--out-doc", str(tmp_path / "c.md")]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    # the memory of one evaluation (1e6 seeds at once) is the first bound it meets
    assert r.returncode == 2 and "fewer --seeds / --eval-seeds" in r.stderr, r.stderr
    assert not (tmp_path / "s.journal").exists()
    cmd[cmd.index("1000000")] = "16"
    r_work = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r_work.returncode == 2 and "--allow-large" in r_work.stderr, r_work.stderr
    reliability(
        "calibrate --trials 1e9 --seeds 1e6",
        "refused up front with its estimate (memory per evaluation, or the work in all), exit 2",
        f"exit 2: `{r.stderr.strip()[:120]}`; with 16 seeds, exit 2: "
        f"`{r_work.stderr.strip()[:120]}`",
    )


def test_calibrate_interrupted_ends_its_workers_at_once(tmp_path, reliability):
    """One Ctrl-C: the evaluations in flight end, the study is kept, no second Ctrl-C needed."""
    import signal
    import time

    cmd = [sys.executable, "-m", "conn_maint.cli.main", "calibrate", "--trials", "50"]
    cmd += ["--seeds", "64", "--workers", "2", "--preset", str(REPO / "config" / "paper.yaml")]
    cmd += ["--study", str(tmp_path / "s.journal"), "--out-config", str(tmp_path / "c.yaml")]
    cmd += ["--out-doc", str(tmp_path / "c.md")]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, start_new_session=True)
    time.sleep(20)  # the workers are evaluating (64 seeds of the paper's dt take minutes)
    t0 = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)  # as a terminal sends Ctrl-C: to the whole group
    try:
        _, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        raise
    took = time.monotonic() - t0
    assert proc.returncode == 130 and "interrupted" in err, err[-2000:]
    group_left = subprocess.run(["pgrep", "-g", str(proc.pid)], capture_output=True, text=True)
    assert group_left.stdout.strip() == "", group_left.stdout
    reliability(
        "one Ctrl-C to calibrate while 2 workers evaluate",
        "the evaluations in flight are ended, the study kept, exit 130; no second Ctrl-C",
        f"exit 130 after {took:.1f} s; no process of its group left",
    )


def test_calibration_round3_space_and_objective():
    """k1 is searched as k1 / (k2 N) and the reading as a category; a preset maps to a point of
    the space and back; the threshold terms vanish exactly when P(split) is 0 at p_fail 0.3 and
    at least 0.5 at 0.4; the eta = 0.5 spread weighs SPREAD_WEIGHT times a plain number."""
    from conn_maint.studies import calibrate

    start = config.load(REPO / "config" / "paper_calibrated.yaml")
    point = calibrate.params_of(start)
    assert point["k1_over_k2n"] == pytest.approx(
        start.estimator.k1 / (start.estimator.k2 * start.robots)
    )
    back = calibrate.candidate_config(config.load(REPO / "config" / "paper.yaml"), point)
    for key in ("estimator.k1", "estimator.k3", "obstacles.x_max", "control.kappa"):
        assert config.flatten(back)[key] == pytest.approx(config.flatten(start)[key], rel=1e-12)
    assert config.flatten(back)[calibrate.READING] == "received"

    def evaluation(split03, split04, spread=1.0):
        ev = {name: {"values": {}, "split": 0.0} for name in calibrate.SCENARIOS}
        for tg in calibrate.PUBLISHED:  # every published number met exactly
            ev[tg.scenario]["values"][tg.name] = [tg.paper]
        ev["eta0.5"]["values"]["est_final_max"] = [6.89 + spread * 6.89]  # residual `spread`
        ev["pfail0.3"], ev["pfail0.4"] = {"split": split03}, {"split": split04}
        return ev

    t = calibrate.terms(evaluation(0.0, 0.5))
    assert t["threshold"] == 0.0 and t["numbers"] == 0.0
    assert t["spread"] == pytest.approx(calibrate.SPREAD_WEIGHT)
    assert calibrate.terms(evaluation(0.0, 0.9))["threshold"] == 0.0
    w = calibrate.THRESHOLD_WEIGHT
    assert calibrate.terms(evaluation(0.1, 0.5))["threshold"] == pytest.approx(w * 0.01)
    assert calibrate.terms(evaluation(0.0, 0.2))["threshold"] == pytest.approx(w * 0.09)
    assert calibrate.loss(evaluation(0.1, 0.2)) == pytest.approx(
        sum(calibrate.terms(evaluation(0.1, 0.2)).values())
    )


def test_threshold_table_counts_every_evaluation_per_reading():
    """The report's threshold table, from hand-made trials: the largest P(0.4) where P(0.3) = 0,
    the largest step with the eta = 0.5 share at that point, the lowest eta = 0.5 share and the
    points that meet the paper's threshold."""
    import optuna

    from conn_maint.studies import calibrate

    dists = calibrate._distributions()
    study = optuna.create_study()
    point = {p.key: (p.lo * p.hi) ** 0.5 if p.log else (p.lo + p.hi) / 2 for p in calibrate.SPACE}
    for reading, p03, p04, eta in (
        ("own", 0.0, 0.25, 0.5),
        ("own", 0.2, 1.0, 0.4),
        ("own", 0.0, 0.6, 0.9),
        ("clean", 0.0, 0.0, 0.0),
    ):
        split = {"pfail0.2": 0.0, "eta0.5": eta, "pfail0.3": p03, "pfail0.4": p04}
        study.add_trial(
            optuna.trial.create_trial(
                params={**point, calibrate.READING: reading},
                distributions=dists,
                value=1.0,
                user_attrs={"split": split},
            )
        )
    rows = {r.split("|")[1].strip(): r for r in calibrate.threshold_table(study)[4:]}
    assert set(rows) == {"own", "clean"}  # readings never evaluated are left out
    assert "| own | 3 | 0.60 | 0.80 (0.20, 1.00; 0.40) | 0.40 | 1 |" in rows["own"]
    assert "| clean | 1 | 0.00 | 0.00 (0.00, 0.00; 0.00) | 0.00 | 0 |" in rows["clean"]


def test_the_answer_reads_the_calibration_journals_without_writing_them(tmp_path):
    """REPRODUCTION.md quotes round 3's studies from their journals; reading one leaves it
    byte-identical (optuna's create_study would append to it)."""
    import shutil

    from conn_maint.studies import calibrate, findings, plan

    for _, rel, _ in plan.CALIBRATION_STUDIES:
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(REPO / rel, tmp_path / rel)
    before = {p: p.read_bytes() for p in tmp_path.rglob("*.journal")}
    text = "\n".join(findings.calibration_evidence(tmp_path))
    assert {p: p.read_bytes() for p in tmp_path.rglob("*.journal")} == before
    assert "every reading, TPE, 300 evaluations" in text and "**0** kept every team" in text
    study = calibrate.load_study(tmp_path / "docs/calibration/round3.journal")
    assert len(calibrate.splits_by_trial(study)) == 300
    assert calibrate.load_study(tmp_path / "absent.journal") is None


def test_calibrate_with_cma_es_searches_one_reading(tmp_path):
    """--sampler cmaes needs exactly one reading (exit 2 and why otherwise); with one, a quick
    study runs and its report names CMA-ES and the reading."""
    base = [sys.executable, "-m", "conn_maint.cli.main", "calibrate", "--quick"]
    base += ["--preset", str(REPO / "config" / "paper.yaml"), "--sampler", "cmaes"]
    out = ["--out-config", str(tmp_path / "f.yaml"), "--out-doc", str(tmp_path / "CAL.md")]
    refused = subprocess.run(
        [*base, "--study", str(tmp_path / "a.journal"), *out], capture_output=True, text=True
    )
    assert refused.returncode == 2 and "--readings" in refused.stderr, refused.stderr
    assert not (tmp_path / "f.yaml").exists()
    cmd = [*base, "--readings", "gradient_noise", "--study", str(tmp_path / "s.journal"), *out]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=850)
    assert r.returncode == 0, r.stderr[-3000:]
    doc = (tmp_path / "CAL.md").read_text()
    assert "optuna CMA-ES" in doc and "| gradient_noise | 3 |" in doc
    assert "--readings gradient_noise --sampler cmaes" in doc  # the command that made it
    assert config.load(tmp_path / "f.yaml").receiver.estimator_input == "gradient_noise"
