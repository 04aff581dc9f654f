"""conn-maint reproduce --quick: the whole study end to end (CI keeps the command working)."""

import subprocess
import sys

import pytest

pytestmark = pytest.mark.timeout(600)


def test_reproduce_quick(tmp_path):
    out = tmp_path / "rep"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "conn_maint.cli.main",
            "reproduce",
            "--quick",
            "--out",
            str(out),
            "--workers",
            "2",
        ],
        capture_output=True,
        text=True,
        timeout=550,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    text = (out / "REPRODUCTION.md").read_text()
    assert "## What moves the findings: the connectivity gain kappa" in text
    section = text.split("## Findings", 1)[1].split("\n## ", 1)[0]
    findings = [
        line for line in section.splitlines() if line.startswith("| ") and line[2:3].isdigit()
    ]
    assert [line.split("|")[1].strip() for line in findings] == [str(i) for i in range(1, 8)]
    for f in (
        "lambda2_pfail0.2.png",
        "u_c_pfail0.2.png",
        "lambda2_eta0.5.png",
        "u_c_eta0.5.png",
        "spectrum_u_c.png",
        "heatmap_p_disconnect.png",
        "p_disconnect_vs_p_fail.png",
        "stress_heatmap_p_disconnect.png",
        "grid.csv",
        "grid_summary.csv",
    ):
        assert (out / f).stat().st_size > 0, f
        if f.endswith(".png"):
            assert f"({f})" in text, f
    # rerunning resumes: the grids are not run again
    r2 = subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", "reproduce", "--quick", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=550,
    )
    assert r2.returncode == 0 and "0 runs run now" in r2.stderr


def test_paired_study_sees_no_effect_where_nu_cannot_reach_the_motion():
    """With kappa = 0, nu enters neither u^c nor the formation bias, so failures and the filter
    cannot change a run: the paired comparison must find no discordant seed at all."""
    from conn_maint.studies import paper_table

    c = paper_table.paired({**paper_table.STRESS, "duration": 0.3}, 6, 0.0)
    for key in (True, False, ("filter", 0.0), ("filter", 0.4)):
        assert (c[key]["more"], c[key]["fewer"]) == (0, 0), key
    assert paper_table.sign_test(0, 0) == 1.0
    assert paper_table.sign_test(13, 5) == pytest.approx(
        0.0963, abs=5e-4
    )  # 2 * P(X <= 5), X ~ Bin(18, 1/2)
