"""files: results are written whole or not at all, with the permissions open() would give them."""

import os
import stat

import pytest

from conn_maint import files


def test_a_failed_write_leaves_the_previous_content_and_no_temporary(tmp_path):
    path = tmp_path / "table.csv"
    files.write_text(path, "old\n")
    with pytest.raises(RuntimeError), files.atomic_open(path) as fh:
        fh.write("half a new ta")
        raise RuntimeError("interrupted")
    assert path.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table.csv"]


@pytest.mark.parametrize("mask", [0o022, 0o077, 0o002])
def test_written_files_get_the_umask_mode_not_a_private_one(tmp_path, mask):
    old = os.umask(mask)
    try:
        files.write_text(tmp_path / "summary.csv", "x\n")
        plain = tmp_path / "plain.csv"
        plain.write_text("x\n")
    finally:
        os.umask(old)
    got = stat.S_IMODE((tmp_path / "summary.csv").stat().st_mode)
    assert got == stat.S_IMODE(plain.stat().st_mode) == 0o666 & ~mask
