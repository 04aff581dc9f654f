"""The style gate, as ament packages have one (ament_flake8): ruff lint and format at line length
99 (ruff.toml), so `colcon test` and `make test` users see what CI sees."""

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def ruff(*args):
    exe = shutil.which("ruff", path=str(Path(sys.executable).parent)) or shutil.which("ruff")
    assert exe, "ruff is pinned in requirements.txt; `make setup` installs it"
    return subprocess.run([exe, *args], cwd=ROOT, capture_output=True, text=True)


def test_ruff_lint_is_clean():
    r = ruff("check", ".")
    assert r.returncode == 0, r.stdout[-3000:]


def test_ruff_format_is_applied():
    r = ruff("format", "--check", ".")
    assert r.returncode == 0, r.stdout[-3000:]
