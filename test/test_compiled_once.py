"""Nothing compiles after the warm-up: the nodes' computations, fed what their messages give them,
find every compiled version they need, and a mission started on a cache the warm-up filled adds
no entry to it (a robot that compiled mid-mission for seconds was declared dead by the world)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.timeout(900)

# In a child process (compilation is frozen for the whole process): warm up as a node does, freeze,
# then feed the roles what the nodes' message parsing returns, in every shape a mission produces.
AFTER_FREEZE = """
import numpy as np
from conn_maint import warmup
from conn_maint.core import config, jit
from conn_maint.recording import cdr, wire
from conn_maint.roles.radio import Radio
from conn_maint.roles.robot import EMPTY_INBOX, RobotController
from conn_maint.ros import messages

RUN = "run-x"
for sets in ({}, {"radio.period": 0.01, "receiver.policy": "lqe", "channel.noise_var": 0.5}):
    cfg = config.Config().replace(**sets)
    warmup.warm_up_world(cfg); warmup.warm_up_relay(cfg); warmup.warm_up_robot(cfg)
    frozen = jit.freeze()
    assert frozen > 20, frozen
    robot = RobotController(cfg, 1)
    for count in (0, 1, 2, 7):
        points = np.arange(2.0 * count).reshape(count, 2)
        perceived = wire.encode_perception(0, RUN, 1, robot.row.p[0], points)
        _, pose, obstacles = messages.parse_perception(perceived, cfg.robots, RUN, 1, 1000)
        for senders in ([], [0], [0, 2, 3]):
            e = wire.inbox_entries(len(senders))
            e["sender"] = senders
            e["arrived"] = np.random.default_rng(count).random(len(senders)) > 0.5
            e["nu"] = np.random.default_rng(count).random(len(senders))
            data = wire.encode_inbox(0, RUN, 1, e)
            _, entries = messages.parse_inbox(data, cfg.robots, RUN, 1, 1000)
            inbox = robot.receive(entries if senders else EMPTY_INBOX)
            for substeps in (cfg.radio_steps, 0):
                robot.tick(pose, obstacles, inbox, substeps)
                robot.step(pose, obstacles, entries, substeps)
    _, poses = messages.raw_points(cdr.encode_pose_array(0, "map", np.eye(5, 2)), 1000, 5)
    Radio(cfg).tick(0, poses, {0: np.zeros(7), 3: np.ones(7)}, [0, 1, 3])
print("ok")
"""


def test_the_roles_need_no_compilation_after_the_warm_up():
    out = subprocess.run([sys.executable, "-c", AFTER_FREEZE], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-3000:]


def test_a_frozen_function_called_with_new_types_raises_at_once():
    code = (
        "import numpy as np\n"
        "from conn_maint.core import jit, law\n"
        "cand = np.zeros((1, 1), np.int64)\n"
        "law.sense_obstacles(0.0, 0.0, np.ones((1, 2)), 1.0, cand, 0)\n"
        "jit.freeze()\n"
        "try:\n"
        "    law.sense_obstacles(0.0, 0.0, np.ones((1, 2), np.float32), 1.0, cand, 0)\n"
        "except TypeError as exc:\n"
        "    print('refused:', exc)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "refused: No matching definition" in out.stdout and "float32" in out.stdout


def _cache_files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*") if p.suffix in (".nbi", ".nbc")}


def test_a_first_mission_on_a_fresh_cache_compiles_nothing(tmp_path):
    """An empty numba cache, the set-up's warm-up, then a mission whose robots sense no, one and
    several obstacles: it completes and the cache holds exactly what the warm-up put there."""
    cache = tmp_path / "numba_cache"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    warm = subprocess.run(
        [sys.executable, "-m", "conn_maint.warmup"], env=env, capture_output=True, text=True
    )
    assert warm.returncode == 0, warm.stderr[-2000:]
    before = _cache_files(cache)
    assert len(before) > 20
    out = tmp_path / "run.mcap"
    # the obstacle field starts at the team: obstacles come in and out of range from the start
    sets = ["obstacles.x_min=-6", "obstacles.x_max=6", "obstacles.count=60"]
    run = subprocess.run(
        [sys.executable, "-m", "conn_maint.cli.main", "run", "--duration", "0.3", "--json"]
        + [arg for s in sets for arg in ("--set", s)]
        + ["--out", str(out)],
        env=env,
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    assert json.loads(run.stdout)["complete"] is True
    assert _cache_files(cache) == before
    sensed = _obstacle_counts(out)
    assert {0, 1} <= sensed and max(sensed) >= 2, sensed


def _obstacle_counts(path) -> set[int]:
    from conn_maint.recording import bag

    return {
        len(msg.obstacles)
        for topic, _, msg in bag.read_messages(path)
        if topic.endswith("/perception")
    }


@pytest.mark.parametrize("given", [None, "3"])
def test_blas_keeps_to_one_thread_unless_the_user_says_otherwise(given):
    """The kernel's threads are the parallelism; a BLAS pool beside them only competes."""
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    if given:
        env["OPENBLAS_NUM_THREADS"] = given
    code = "import conn_maint, numpy, os; print(os.environ['OPENBLAS_NUM_THREADS'])"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == (given or "1"), out.stderr


# In a child process on a copy of the package (its compiled code cached beside the sources, as
# in a checkout): the weights of two robots 1 m apart, and whether they came from the cache.
WEIGHTS = """
import json
import numpy as np
from conn_maint.core import spectrum
a = np.zeros((2, 2))
spectrum.weight_matrix(np.array([[0.0, 0.0], [1.0, 0.0]]), 10.0, 1.0, a)
print(json.dumps([a[0, 1], sum(spectrum.weight_matrix.stats.cache_hits.values())]))
"""


def test_a_cached_function_is_compiled_again_when_a_module_it_inlines_changes(tmp_path):
    """numba stamps a cache entry with its own module's source only; spectrum.weight_matrix
    inlines law.edge_weight. Changing law.py alone must not leave the old weights in the cache
    (nor must an unchanged source miss it)."""
    import shutil

    import conn_maint

    package = tmp_path / "conn_maint"
    shutil.copytree(
        Path(conn_maint.__file__).parent, package, ignore=shutil.ignore_patterns("__pycache__")
    )
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["PYTHONPATH"] = str(tmp_path)

    def weights():
        out = subprocess.run(
            [sys.executable, "-c", WEIGHTS], env=env, cwd=tmp_path, capture_output=True, text=True
        )
        assert out.returncode == 0, out.stderr
        return json.loads(out.stdout)

    first, again = weights(), weights()
    assert first[1] == 0 and again == [first[0], 1]  # compiled, then loaded
    law = package / "core" / "law.py"
    law.write_text(
        law.read_text().replace(
            "return math.exp(-d2 / (2.0 * s2))", "return 2.0 * math.exp(-d2 / (2.0 * s2))"
        )
    )
    changed = weights()
    assert changed == [2.0 * first[0], 0]  # compiled again from the new law
