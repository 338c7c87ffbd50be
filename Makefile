# Quick start: `make demo` and `make test` set everything up themselves (Python 3.11+ is all they need).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
# DDS stays on this machine; a fixed domain keeps the demo apart from other ROS graphs here.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
DEMO_DOMAIN_ID ?= 37

.PHONY: setup demo test clean

$(STAMP): requirements.txt requirements-dev.txt setup.py
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements-dev.txt
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps -e .
	touch $(VENV)/COLCON_IGNORE $(STAMP)

setup: $(STAMP)

demo: setup
	ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-$(DEMO_DOMAIN_ID)} $(PY) -m pam_joint_control.demo $(ARGS)

test: setup
	$(PY) -m pytest -q test $(ARGS)

clean:
	rm -rf $(VENV) build install log runs .pytest_cache
