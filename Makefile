# flexarm: build / run / test entry points.
# Everything runs from the project virtual environment in .venv (created on demand).

SHELL := /bin/bash
.DEFAULT_GOAL := help

# Keep Fast DDS discovery on the loopback interface (never multicast out of the NIC).
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
# Domain for the demo / manual runs; tests pick their own per-run domain id.
ROS_DOMAIN_ID ?= 42
export ROS_DOMAIN_ID
export PYTHONUNBUFFERED := 1
# The ros-wheels bootstrapper sets this when it re-executes python with LD_LIBRARY_PATH;
# inheriting it without that path breaks `import rclpy`, so never pass it on.
unexport _ROS_WHEELS_BOOTSTRAP_COMPLETE

VENV   := .venv
PY     := $(VENV)/bin/python
PIP    := $(PY) -m pip
COLCON := $(abspath $(VENV))/bin/colcon
STAMP  := $(VENV)/.stamp
TEST_STAMP := $(VENV)/.test-stamp
PKGS   := flexarm_sim flexarm_control flexarm_payload

.PHONY: help venv demo test bench soak reproduce colcon clean distclean

help:
	@echo "flexarm make targets:"
	@echo "  venv       create .venv, install requirements.txt and the three packages (editable)"
	@echo "  demo       run the end-to-end demo (python -m flexarm_payload.demo), ROS_DOMAIN_ID=$(ROS_DOMAIN_ID)"
	@echo "  test       run the test suite (pytest tests, 2 xdist workers: TEST_WORKERS=2)"
	@echo "  bench      run the benchmarks (bench/run.py)"
	@echo "  soak       run the soak benchmark (bench/soak.py: RSS of plant and controller over many trials)"
	@echo "  reproduce  regenerate the reported results (python -m flexarm_payload.papers)"
	@echo "  colcon     colcon build of ros_ws (plain install, no --symlink-install)"
	@echo "  clean      remove build products, caches and outputs (keeps .venv)"
	@echo "  distclean  clean + remove .venv"

venv: $(STAMP)

$(STAMP): requirements.txt $(foreach p,$(PKGS),$(p)/setup.py)
	test -x $(PY) || python3 -m venv $(VENV)
	$(PIP) install -r requirements.txt
	# compat mode = plain .pth path entries: with the default finder-based editable mode the
	# top-level folders (e.g. ./flexarm_sim, no __init__.py) shadow the real packages as
	# namespace packages whenever python runs with the repo root on sys.path (python -m ...).
	$(PIP) install --config-settings editable_mode=compat \
		-e ./flexarm_sim -e ./flexarm_control -e ./flexarm_payload
	touch $@

demo: $(STAMP)
	$(PY) -m flexarm_payload.demo

# the test-only tools (requirements-test.txt) on top of the run-time venv
$(TEST_STAMP): requirements-test.txt $(STAMP)
	$(PIP) install -r requirements-test.txt
	touch $@

# two pytest-xdist workers, one test file each at a time (module fixtures run once; each worker
# has its own ROS_DOMAIN_ID, tests/conftest.py)
TEST_WORKERS ?= 2
test: $(TEST_STAMP)
	$(PY) -m pytest -q -p no:cacheprovider --durations=15 -n $(TEST_WORKERS) --dist loadfile tests

bench: $(STAMP)
	$(PY) bench/run.py

soak: $(STAMP)
	$(PY) bench/soak.py

reproduce: $(STAMP)
	$(PY) -m flexarm_payload.papers

colcon: $(STAMP)
	cd ros_ws && $(COLCON) build

clean:
	rm -rf ros_ws/build ros_ws/install ros_ws/log out bench-results.json .pytest_cache
	rm -rf $(foreach p,$(PKGS),$(p)/build $(p)/$(p).egg-info)
	find . -path ./$(VENV) -prune -o \( -name __pycache__ -o -name '*.nbi' -o -name '*.nbc' \) -print0 \
		| xargs -0 rm -rf

distclean: clean
	rm -rf $(VENV)
