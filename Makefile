# vspeed_ros: the two commands are `make demo` and `make test`.
SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed
BUILD_STAMP := install/.built
# Test extras: the ROS 2 Jazzy launch system (no PyPI wheels), from wheels vendored
# beside the repository; installed apart from the venv (never needed at run time).
# Beside the repository, or (a clone elsewhere on this machine) the workplace's.
LAUNCH_VENDOR := $(firstword $(wildcard ../shared/vendor/ros2-launch-jazzy /work/shared/vendor/ros2-launch-jazzy) ../shared/vendor/ros2-launch-jazzy)
LAUNCH_EXTRAS := build/launch-extras
LAUNCH_STAMP := $(LAUNCH_EXTRAS)/.installed
ENV := source launch_scripts/env.sh &&
# Loopback-only DDS and a domain id of our own for every process make starts.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
PYTEST_ARGS ?=
VIDEO ?=
CALIB ?=

.PHONY: setup test demo bench lint clean help
help:
	@echo "make setup   create .venv (ROS 2 Jazzy from PyPI) and build the package"
	@echo "make test    run the whole test suite (sets up first)"
	@echo "make demo    render a road, replay it through the nodes, report speeds"
	@echo "             (make demo VIDEO=clip.mp4 [CALIB=road.yaml] [TRUTH=truth.csv] for your own footage)"
	@echo "make bench   run the benchmarks under bench/"

setup: $(BUILD_STAMP) $(if $(wildcard $(LAUNCH_VENDOR)/SHA256SUMS),$(LAUNCH_STAMP),no-launch-extras)

$(STAMP): requirements/venv.txt requirements/constraints.txt
	@echo "[setup] creating virtual environment $(VENV)"
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV) \
	  || { echo "[setup] FAILED: could not create $(VENV) with $(PYTHON)" >&2; exit 1; }
	@echo "[setup] installing pinned dependencies (requirements/venv.txt)"
	@$(VENV)/bin/python -m pip install --disable-pip-version-check -q \
	  -r requirements/venv.txt -c requirements/constraints.txt 2>&1 \
	  | { grep -v 'is ignored: it is neither a file nor a directory' || true; } \
	  || { echo "[setup] FAILED: pip could not install requirements/venv.txt" >&2; exit 1; }
	@touch $@

$(BUILD_STAMP): $(STAMP) setup.py setup.cfg package.xml $(wildcard launch_scripts/*.launch.py) $(wildcard config/*)
	@echo "[setup] building with colcon (symlink install)"
	@mkdir -p log && source $(VENV)/bin/activate && export AMENT_PREFIX_PATH="$$VIRTUAL_ENV" CMAKE_PREFIX_PATH="$$VIRTUAL_ENV" \
	  && colcon build --symlink-install --event-handlers console_cohesion- > log/colcon-build.txt 2>&1 \
	  || { mkdir -p log; echo "[setup] FAILED: colcon build (see log/colcon-build.txt)" >&2; tail -20 log/colcon-build.txt >&2 || true; exit 1; }
	@echo "[setup] compiling the numba flow and motion kernels into their cache"
	@$(ENV) python -c "from vspeed_ros.core.flow import make_flow_estimator as m; \
	  [m(name) for name in ('hs', 'hs_pyramid')]; import numpy as np; \
	  from vspeed_ros.core.motion.residual_kernels import camera_residual as r; \
	  r(np.zeros((2, 2, 2), np.float32), np.eye(2, 3))" \
	  || { echo "[setup] FAILED: compiling the numba kernels" >&2; exit 1; }
	@touch $@
	@echo "[setup] done: source launch_scripts/env.sh for a shell with vspeed_ros"

# launch_testing's pytest plugin does not load under pytest 9 (its hooks take the
# removed 'path' argument), so the wheels go to a folder of their own with
# --target, off the venv's path: test/launch_support.py puts it on sys.path for
# the launch tests only. `lark` comes with the venv (lark-parser, constraints.txt).
$(LAUNCH_STAMP): $(STAMP) $(LAUNCH_VENDOR)/SHA256SUMS requirements/launch-test.txt
	@echo "[setup] installing the ROS 2 launch wheels of $(LAUNCH_VENDOR) into $(LAUNCH_EXTRAS) (test extras)"
	@(cd $(LAUNCH_VENDOR) && sha256sum --check --quiet SHA256SUMS) \
	  || { echo "[setup] FAILED: $(LAUNCH_VENDOR): a wheel does not match SHA256SUMS" >&2; exit 1; }
	@rm -rf $(LAUNCH_EXTRAS) && $(VENV)/bin/python -m pip install --disable-pip-version-check -q \
	  --no-deps --target $(LAUNCH_EXTRAS) $(LAUNCH_VENDOR)/*.whl -r requirements/launch-test.txt 2>&1 \
	  | { grep -v 'is ignored: it is neither a file nor a directory' || true; } \
	  || { echo "[setup] FAILED: pip could not install the launch wheels" >&2; exit 1; }
	@touch $@

.PHONY: no-launch-extras
no-launch-extras:
	@echo "[setup] $(LAUNCH_VENDOR) not found: the launch-system tests will be skipped"

test: setup
	@$(ENV) python -m pytest test $(PYTEST_ARGS)

demo: setup
	@$(ENV) python -m vspeed_ros.cli.demo $(if $(VIDEO),--video "$(VIDEO)") $(if $(CALIB),--calibration "$(CALIB)") $(if $(TRUTH),--truth "$(TRUTH)") --out out

bench: setup
	@$(ENV) for b in bench/*.py; do echo "== $$b"; python "$$b"; done

clean:
	rm -rf build install log out
