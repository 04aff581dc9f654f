"""Domain leases: one run per ROS_DOMAIN_ID on a host, the parts of one run sharing theirs, one
core part per run, and lock files that no planted link can redirect."""

import os
import stat
from pathlib import Path

import pytest

from conn_maint import files
from conn_maint.processes import domains
from conn_maint.processes.domains import DomainError, DomainLease


@pytest.fixture
def lock_dir(tmp_path, monkeypatch):
    d = tmp_path / "locks"
    monkeypatch.setenv(domains.LOCK_DIR_ENV, str(d))
    return d


def test_leases_of_two_runs_are_exclusive(lock_dir):
    a = DomainLease(run_id="run-a")
    b = DomainLease(run_id="run-b")
    try:
        assert a.domain_id != b.domain_id
        with pytest.raises(DomainError, match=r"in use on this host by another run \(run-a\)"):
            DomainLease(a.domain_id, run_id="run-c")
    finally:
        a.release()
        b.release()
    DomainLease(a.domain_id, run_id="run-c").release()  # free again once released


def test_teams_under_namespaces_share_a_domain_each_with_its_own_lease(lock_dir):
    root = DomainLease(run_id="run-a")
    one = DomainLease(root.domain_id, run_id="run-b", namespace="/team1")
    two = DomainLease(root.domain_id, run_id="run-c", namespace="team2")
    try:
        with pytest.raises(DomainError, match="namespace /team1 is in use .* another run"):
            DomainLease(root.domain_id, run_id="run-d", namespace="/team1")
        with pytest.raises(DomainError, match=r"in use on this host by another run \(run-a\)"):
            DomainLease(root.domain_id, run_id="run-e")
    finally:
        for lease in (root, one, two):
            lease.release()
    DomainLease(root.domain_id, run_id="run-d", namespace="/team1").release()  # free again


def test_the_parts_of_one_run_share_its_domain_with_one_core(lock_dir, reliability):
    core = DomainLease(7, run_id="run-x", core=True)
    robots = DomainLease(7, run_id="run-x", core=False)
    more = DomainLease(7, run_id="run-x", core=False)
    try:
        with pytest.raises(DomainError, match="already has a core part of run run-x"):
            DomainLease(7, run_id="run-x", core=True)
        with pytest.raises(DomainError, match="another run"):
            DomainLease(7, run_id="run-y", core=False)
    finally:
        for lease in (core, robots, more):
            lease.release()
    DomainLease(7, run_id="run-y").release()
    reliability(
        "--part core and --part robots of one run id on one host; a second core part",
        "the parts share the domain; a second core part of the run is named as the cause",
        "core + 2 robots parts leased domain 7 together; a second core: 'already has a core "
        "part of run run-x'; another run: 'in use by another run'",
    )


def test_a_link_planted_in_the_lock_directory_is_never_followed(lock_dir, tmp_path, reliability):
    files.private_dir(lock_dir)
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    for name in ("3.run", "3.lock"):
        (lock_dir / name).symlink_to(victim)
    with pytest.raises(DomainError, match="symbolic link is never followed"):
        DomainLease(3, run_id="run-z")
    assert victim.read_text() == "precious\n"
    reliability(
        "a symbolic link planted where a domain lock file goes",
        "never followed: the lease is refused, the file it points to untouched",
        "DomainError naming the lock file; the target kept its content",
    )


def test_the_lock_directory_must_be_private(tmp_path, monkeypatch):
    open_dir = tmp_path / "shared"
    open_dir.mkdir(mode=0o777)
    os.chmod(open_dir, 0o777)
    monkeypatch.setenv(domains.LOCK_DIR_ENV, str(open_dir))
    with pytest.raises(files.OutputFileError, match="not a private directory"):
        DomainLease(run_id="run-a")
    made = files.private_dir(tmp_path / "new" / "dir")
    assert stat.S_IMODE(made.stat().st_mode) == 0o700


def test_the_default_state_directory_is_private_and_the_users(monkeypatch, tmp_path):
    monkeypatch.delenv(files.STATE_DIR_ENV, raising=False)
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    d = files.state_dir()
    assert d == tmp_path / "conn_maint" and stat.S_IMODE(d.stat().st_mode) == 0o700


def test_a_domain_leased_by_another_users_run_is_refused(tmp_path, monkeypatch, reliability):
    """Leases are the host's, not kept in a user's own state directory: a run whose user has
    another state directory (another user, as far as conn_maint can tell) holds a domain, and
    this one is refused it. The lock files are open to every user (0666 in a sticky directory),
    so a process of any uid can take their flock."""
    import shutil
    import subprocess
    import sys
    import tempfile

    host_tmp = tempfile.mkdtemp(prefix="conn_maint_users_", dir="/tmp")
    env = {k: v for k, v in os.environ.items() if k != domains.LOCK_DIR_ENV}
    other_state = tmp_path / "other_user_state"
    env.update(TMPDIR=host_tmp, CONN_MAINT_STATE_DIR=str(other_state))
    code = (
        "import time\n"
        "from conn_maint.processes.domains import DomainLease\n"
        "lease = DomainLease(17, run_id='run-other-user'); print('held', flush=True)\n"
        "time.sleep(60)"
    )
    holder = subprocess.Popen(
        [sys.executable, "-c", code],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held", holder.stderr.read()
        monkeypatch.delenv(domains.LOCK_DIR_ENV, raising=False)
        monkeypatch.setenv(files.STATE_DIR_ENV, str(tmp_path / "my_state"))
        monkeypatch.setattr(tempfile, "tempdir", host_tmp)
        shared = domains.lock_dir()
        assert shared == Path(host_tmp) / domains.HOST_LOCK_DIR
        assert stat.S_IMODE(shared.stat().st_mode) == 0o1777
        assert stat.S_IMODE((shared / "17.lock").stat().st_mode) == 0o666
        with pytest.raises(DomainError, match=r"in use on this host by another run \(run-other"):
            DomainLease(17, run_id="run-mine")
        free = DomainLease(run_id="run-mine")  # a free one is taken instead
        assert free.domain_id != 17
        free.release()
    finally:
        holder.kill()
        holder.communicate()
        shutil.rmtree(host_tmp, ignore_errors=True)
    reliability(
        "two users' runs on one host ask for the same ROS_DOMAIN_ID",
        "the second is refused, naming the first run; a free domain is leased instead",
        "a run with another user's state directory held domain 17: this one's lease of 17 "
        "refused ('in use ... (run-other-user)'), its automatic lease took another; the lock "
        "directory is the host's (1777), its files 0666",
    )


@pytest.mark.parametrize("mode, owner", [(0o1777, None), (0o700, 65534)])
def test_an_xdg_runtime_dir_open_to_others_or_not_ours_is_refused(
    tmp_path, monkeypatch, mode, owner
):
    if owner is not None and os.getuid() != 0:
        pytest.skip("needs root to make a directory another user's")
    runtime = tmp_path / "runtime"
    runtime.mkdir()
    os.chmod(runtime, mode)
    if owner is not None:
        os.chown(runtime, owner, -1)
    monkeypatch.delenv(files.STATE_DIR_ENV, raising=False)
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(runtime))
    with pytest.raises(files.OutputFileError, match="XDG_RUNTIME_DIR .* not a private directory"):
        files.state_dir()
    assert not (runtime / "conn_maint").exists()
