# One-command set-up: every target bootstraps .venv from requirements.txt, builds tf2_msgs
# (missing from the pip wheels) into it, installs the ament_python packages into it
# (console scripts in .venv/bin) and colcon-builds ros2_ws (executables in
# ros2_ws/install/<pkg>/lib/<pkg>/). Re-runs skip what is current.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PKGS := irb1200_plumbing irb1200_description irb1200_control irb1200_tasks irb1200_bag irb1200_report irb1200_foxglove irb1200_bringup
MSGS := $(wildcard ros2_ws/src/tf2_msgs/msg/*.msg) ros2_ws/src/tf2_msgs/CMakeLists.txt ros2_ws/src/tf2_msgs/package.xml
SRC := $(shell find ros2_ws/src -path ros2_ws/src/tf2_msgs -prune -o -type f \( -name '*.py' -o -name '*.yaml' -o -name '*.xml' -o -name '*.urdf' -o -name 'setup.cfg' -o -path '*/resource/*' \) -print 2>/dev/null)
PYTEST_ARGS ?=
# two pytest-xdist workers, handed the tests in the order conftest sorts them in (the slowest
# first, the missions' readers last), a group that shares a dear fixture (conftest.SHARED) to
# one of them; `make test XDIST=` runs the suite in one process
XDIST ?= -n 2 --dist loadgroup --no-loadscope-reorder

.PHONY: all setup test test-unit lint demo clean

all: setup

setup: $(VENV)/.msgs $(VENV)/.pkgs ros2_ws/install/.built

$(VENV)/.deps: requirements.txt requirements-pip.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt
	touch $@

# the wheels' ament prefix is the venv itself: tf2_msgs goes there, libraries in .venv/lib
# (on the LD_LIBRARY_PATH the wheels' bootstrapper sets), the module in site-packages
$(VENV)/.msgs: $(VENV)/.deps $(MSGS)
	cd ros2_ws && AMENT_PREFIX_PATH="$(CURDIR)/$(VENV)" PATH="$(CURDIR)/$(VENV)/bin:$$PATH" ../$(VENV)/bin/colcon \
		build --event-handlers console_cohesion- --base-paths src/tf2_msgs --build-base build/venv \
		--merge-install --install-base ../$(VENV) > ../$(VENV)/colcon_msgs.log 2>&1 \
		|| (cat ../$(VENV)/colcon_msgs.log; exit 1)
	touch $@

$(VENV)/.pkgs: $(VENV)/.deps $(VENV)/.msgs $(SRC)
	$(PY) -m pip install --quiet --no-deps --no-build-isolation --force-reinstall $(addprefix ./ros2_ws/src/,$(PKGS))
	rm -rf ros2_ws/src/*/build ros2_ws/src/*/*.egg-info  # setuptools' leftovers would go stale
	touch $@

ros2_ws/install/.built: $(VENV)/.deps $(SRC)
	cd ros2_ws && PATH="$(CURDIR)/$(VENV)/bin:$$PATH" ../$(VENV)/bin/colcon build --event-handlers console_cohesion- \
		--base-paths src --packages-ignore tf2_msgs > ../$(VENV)/colcon.log 2>&1 || (cat ../$(VENV)/colcon.log; exit 1)
	touch $@

lint: $(VENV)/.deps
	$(VENV)/bin/ruff check ros2_ws/src tests bench tools

test: setup lint
	$(PY) -m pytest tests $(XDIST) $(PYTEST_ARGS)

# the ROS-free unit tests of the cores: no node, no DDS, no subprocess
test-unit: setup lint
	$(PY) -m pytest tests -m "not ros and not mission and not cli" $(XDIST) $(PYTEST_ARGS)

demo: setup
	$(VENV)/bin/irb1200 mission

clean:
	rm -rf $(VENV) ros2_ws/build ros2_ws/install ros2_ws/log
