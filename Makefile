# The README's two commands are `make run` and `make test`; both set up .venv/ first when needed.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
STAMP := $(VENV)/.installed
PIP_STAMP := $(VENV)/.pip-installed
IFACE_STAMP := $(VENV)/.interfaces-built
IFACE_SOURCES := $(wildcard conn_maint_interfaces/msg/*.msg) conn_maint_interfaces/CMakeLists.txt conn_maint_interfaces/package.xml $(wildcard ros_interfaces/tf2_msgs/*/*)
OUT ?= out

.PHONY: setup run sim test lint reliability colcon-check bench bench-memory clean ros2

setup: $(STAMP)

# Re-run pip only when the pins or the package metadata change (fast when nothing changed).
$(PIP_STAMP): requirements.txt requirements-build.txt setup.py setup.cfg package.xml
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -r requirements.txt -r requirements-build.txt
	$(VENV)/bin/python -m pip install --quiet --no-deps -e .
	touch $(PIP_STAMP)

# The mission's messages (conn_maint_interfaces, rosidl) and tf2_msgs (for /tf; no registry
# publishes it: ros_interfaces/), built into the venv's own prefix.
$(IFACE_STAMP): $(PIP_STAMP) tools/build_interfaces.py $(IFACE_SOURCES)
	$(VENV)/bin/python tools/build_interfaces.py --venv $(VENV)
	$(VENV)/bin/python tools/build_interfaces.py --venv $(VENV) --source ros_interfaces/tf2_msgs
	touch $(IFACE_STAMP)

$(STAMP): $(PIP_STAMP) $(IFACE_STAMP)
	$(VENV)/bin/python -m conn_maint.warmup
	touch $(STAMP)

# The default mission through the distributed system: supervisor, world, relay, monitor, 5 robot processes.
run: $(STAMP)
	mkdir -p $(OUT)
	$(VENV)/bin/conn-maint run --scenario config/default.yaml --out $(OUT)/default.mcap --summary-out $(OUT)/summary.json

# The same scenario in the batch simulator (seconds instead of a minute).
sim: $(STAMP)
	mkdir -p $(OUT)
	$(VENV)/bin/conn-maint sim --scenario config/default.yaml --out $(OUT)/sim.mcap --summary-out $(OUT)/sim_summary.json

# The real ros2cli and ros2 launch in .venv (.venv/bin/ros2 works in a plain shell): wheels from
# ROS_WHEELS (tools/build_ros_wheels.sh builds them from the Jazzy sources), plus the interface
# packages of ros_interfaces/ and conn_maint in the venv's ament index (tools/install_ros2.py).
ROS_WHEELS ?= wheels/ros
ROS2_STAMP := $(VENV)/.ros2-installed
ros2: $(ROS2_STAMP)

$(ROS2_STAMP): $(STAMP) tools/install_ros2.py requirements-ros2.txt $(wildcard ros_interfaces/*/*/*)
	$(VENV)/bin/python tools/install_ros2.py --venv $(VENV) --wheels $(ROS_WHEELS)
	touch $(ROS2_STAMP)

# The style gate: ruff lint and format check (ruff.toml; also test/test_style.py).
lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

test: $(STAMP)
	$(VENV)/bin/python -m pytest -q test

# docs/RELIABILITY.md: the fault and bad-input tests, with what each observed.
reliability: $(STAMP)
	CONN_MAINT_RELIABILITY_OUT=$(CURDIR)/docs/RELIABILITY.md $(VENV)/bin/python -m pytest -q test/test_faults.py \
	    test/test_faults_hangs.py test/test_isolation.py test/test_sweep.py test/test_lockstep_stalls.py \
	    test/test_outputs.py test/test_domains.py test/test_replay.py \
	    test/test_owned_records.py test/test_environment.py test/test_config.py test/test_namespaces.py \
	    test/test_reproduce.py::test_calibrate_with_an_absurd_budget_is_refused_up_front \
	    test/test_reproduce.py::test_calibrate_interrupted_ends_its_workers_at_once \
	    test/test_ros_system.py::test_monitor_killed_leaves_a_readable_record

# Build the package with colcon in a throw-away workspace, as on a Jazzy machine, and check that the
# console scripts land where `ros2 run conn_maint <exe>` looks for them.
colcon-check: $(STAMP)
	bash .ci/colcon_check.sh

bench: $(STAMP)
	$(VENV)/bin/conn-maint bench sim
	$(VENV)/bin/conn-maint bench ros

bench-memory: $(STAMP)  # a 100 000-step lockstep mission: about 15 min here
	$(VENV)/bin/conn-maint bench memory

clean:
	rm -rf $(VENV) $(OUT) build install log
