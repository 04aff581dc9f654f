"""Domain leases: one run per ROS_DOMAIN_ID on a host, the parts of one run sharing theirs, one
core part per run, and lock files that no planted link can redirect."""

import os
import stat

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
