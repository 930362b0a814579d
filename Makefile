# cyl workbench: `make test` and `make demo` set everything up themselves.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PKGS := ros2_ws/src/cyl_sim ros2_ws/src/cyl_msgs_util ros2_ws/src/cyl_control
PKG_FILES := $(foreach p,$(PKGS),$(p)/setup.py $(p)/package.xml $(wildcard $(p)/config/*.yaml)) \
	tools/pyproject.toml $(wildcard tools/cyl_venv/*.py)
STAMP := $(VENV)/.setup-stamp
PIP_VERSION := 26.3

.PHONY: setup test demo bench clean

setup: $(STAMP)

$(STAMP): requirements.txt $(PKG_FILES)
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info[:2] in ((3, 11), (3, 12)) else "Python 3.11 or 3.12 is required (ros-jazzy wheels)")'
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check pip==$(PIP_VERSION)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps $(foreach p,$(PKGS) tools,-e $(p))
	$(PY) -m cyl_venv.ament_shim --prefix $(VENV)
	touch $(STAMP)

test: setup
	$(PY) -m pytest tests -q

demo: setup
	$(VENV)/bin/cyl paper --out out/paper

bench: setup
	$(PY) bench/run.py

clean:
	rm -rf $(VENV) out ros2_ws/build ros2_ws/install ros2_ws/log
