# Quick start: `make demo` and `make test` set everything up themselves (Python 3.11-3.13 is all they need).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
# --no-compile: byte-compiling every ROS message package at install time doubles the install; Python
# compiles what is imported on first use instead.
PIP    := $(PY) -m pip --disable-pip-version-check --quiet
RUNTIME_STAMP := $(VENV)/.runtime-installed
DEV_STAMP     := $(VENV)/.dev-installed
BENCH_STAMP   := $(VENV)/.bench-installed
# DDS stays on this machine unless you chose otherwise; a fixed domain keeps the demo apart from other graphs.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
DEMO_DOMAIN_ID ?= 37

.PHONY: setup demo test test-fast test-realtime-faults lint reproduce bench docs clean

$(RUNTIME_STAMP): requirements.txt setup.py
	@$(PYTHON) -c 'import sys; v = sys.version_info[:2]; sys.exit(0 if (3, 11) <= v <= (3, 13) else \
	  f"pam_joint needs Python 3.11-3.13 (ROS 2 Jazzy wheels); {sys.executable} is {v[0]}.{v[1]}")'
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install --no-compile -r requirements.txt
	$(PIP) install --no-deps -e .
	$(PY) -m pam_joint_control.tooling.kernel_warmup
	touch $(VENV)/COLCON_IGNORE $@

$(DEV_STAMP): $(RUNTIME_STAMP) requirements-dev.txt
	$(PIP) install --no-compile -r requirements-dev.txt
	touch $@

$(BENCH_STAMP): $(RUNTIME_STAMP) requirements-bench.txt
	$(PIP) install --no-compile -r requirements-bench.txt
	touch $@

setup: $(DEV_STAMP)

demo: $(RUNTIME_STAMP)
	ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-$(DEMO_DOMAIN_ID)} $(PY) -m pam_joint_control.graph.demo $(ARGS)

# The paper's experiments and the measured claims into runs/reproduce/ (REPORT.md, results.json, figures); about 7 min on two cores.
reproduce: $(RUNTIME_STAMP)
	ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-$(DEMO_DOMAIN_ID)} $(PY) -m pam_joint_control.experiments.reproduce $(ARGS)

# Performance figures against their baselines, one invocation (about 3 min on two cores):
# runs/bench/bench.json, and docs/performance/latest.md with one JSON per run in docs/performance/runs/.
bench: $(BENCH_STAMP)
	ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-$(DEMO_DOMAIN_ID)} $(PY) -m pam_joint_control.bench.benchmarks all --publish docs/performance $(ARGS)

# The linter, then every test (unit, in-process ROS, real graphs).
test: lint
	$(PY) -m pytest -q test $(ARGS)

# Faults against the real-time graph (SIGKILL, SIGSTOP, floods, two joints), judged from the bags;
# not in `make test`: on two shared cores a busy neighbour makes them fail (about 3 in 10 beside one).
test-realtime-faults: $(DEV_STAMP)
	$(PY) -m pytest -q -s test/graph/realtime_faults_soak.py $(ARGS)

# The unit tests alone: no rclpy, no processes.
test-fast: $(DEV_STAMP)
	$(PY) -m pytest -q test/unit $(ARGS)

lint: $(DEV_STAMP)
	$(PY) -m ruff check .

# The generated reference pages of docs/ (topics, parameters); a test checks they are current.
docs: $(RUNTIME_STAMP)
	$(PY) -m pam_joint_control.tooling.reference_tables

clean:
	rm -rf $(VENV) build install log runs .pytest_cache .hypothesis
