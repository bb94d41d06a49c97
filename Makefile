# One-command set-up: every target bootstraps .venv from requirements.txt, installs the
# three ament_python packages into it (console scripts in .venv/bin) and colcon-builds
# ros2_ws (executables in ros2_ws/install/<pkg>/lib/<pkg>/). Re-runs skip what is current.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PKGS := irb1200_description irb1200_control irb1200_tasks
SRC := $(shell find ros2_ws/src -type f \( -name '*.py' -o -name '*.yaml' -o -name '*.xml' -o -name '*.urdf' -o -name 'setup.cfg' -o -path '*/resource/*' \) 2>/dev/null)
PYTEST_ARGS ?=

.PHONY: all setup test test-unit lint demo clean

all: setup

setup: $(VENV)/.pkgs ros2_ws/install/.built

$(VENV)/.deps: requirements.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt
	touch $@

$(VENV)/.pkgs: $(VENV)/.deps $(SRC)
	$(PY) -m pip install --quiet --no-deps --no-build-isolation --force-reinstall $(addprefix ./ros2_ws/src/,$(PKGS))
	rm -rf ros2_ws/src/*/build ros2_ws/src/*/*.egg-info  # setuptools' leftovers would go stale
	touch $@

ros2_ws/install/.built: $(VENV)/.deps $(SRC)
	cd ros2_ws && PATH="$(CURDIR)/$(VENV)/bin:$$PATH" ../$(VENV)/bin/colcon build --event-handlers console_cohesion- \
		--base-paths src > ../$(VENV)/colcon.log 2>&1 || (cat ../$(VENV)/colcon.log; exit 1)
	touch $@

lint: $(VENV)/.deps
	$(VENV)/bin/ruff check ros2_ws/src tests bench

test: setup lint
	$(PY) -m pytest tests $(PYTEST_ARGS)

# the ROS-free unit tests of the cores: no node, no DDS, no subprocess
test-unit: setup lint
	$(PY) -m pytest tests -m "not ros and not mission and not cli" $(PYTEST_ARGS)

demo: setup
	$(VENV)/bin/irb1200 mission

clean:
	rm -rf $(VENV) ros2_ws/build ros2_ws/install ros2_ws/log
