"""conn-maint reproduce --quick: the whole study end to end (CI keeps the command working)."""

import subprocess
import sys

import pytest

pytestmark = pytest.mark.timeout(600)


def test_reproduce_quick(tmp_path):
    out = tmp_path / "rep"
    r = subprocess.run([sys.executable, "-m", "conn_maint.cli.main", "reproduce", "--quick", "--out", str(out),
                        "--workers", "2"], capture_output=True, text=True, timeout=550)
    assert r.returncode == 0, r.stderr[-3000:]
    text = (out / "REPRODUCTION.md").read_text()
    section = text.split("## Findings", 1)[1].split("\n## ", 1)[0]
    findings = [line for line in section.splitlines() if line.startswith("| ") and line[2:3].isdigit()]
    assert [line.split("|")[1].strip() for line in findings] == [str(i) for i in range(1, 8)]
    for f in ("lambda2_pfail0.2.png", "u_c_pfail0.2.png", "lambda2_eta0.5.png", "u_c_eta0.5.png",
              "spectrum_u_c.png", "heatmap_p_disconnect.png", "p_disconnect_vs_p_fail.png",
              "stress_heatmap_p_disconnect.png", "grid.csv", "grid_summary.csv"):
        assert (out / f).stat().st_size > 0, f
        if f.endswith(".png"):
            assert f"({f})" in text, f
    # rerunning resumes: the grids are not run again
    r2 = subprocess.run([sys.executable, "-m", "conn_maint.cli.main", "reproduce", "--quick", "--out", str(out)],
                        capture_output=True, text=True, timeout=550)
    assert r2.returncode == 0 and "0 runs run now" in r2.stderr
