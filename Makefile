# Two commands do all the set-up on a fresh machine:
#   make demo   the paper's scenario, with metrics and figures (creates .venv on first use)
#   make test   the test suite (what CI runs)
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
OUT ?= out/paper
# DDS isolation: localhost-only discovery for everything started here, in ROS_DOMAIN_ID if set, else
# in free domains the package chooses (multiagent_ptc/team/domain.py: launcher, tests, benchmarks)
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
# the ROS wheels' .pth sets LD_LIBRARY_PATH; never hand it on to another interpreter
unexport LD_LIBRARY_PATH _ROS_WHEELS_BOOTSTRAP_COMPLETE

SOURCES := $(shell find multiagent_ptc config -type f \( -name '*.py' -o -name '*.yaml' -o -name '*.urdf' \)) setup.py setup.cfg package.xml

# pytest-xdist workers: the process tests mostly wait on DDS discovery and on their peers, not on
# a core, so more workers than the 2 cores pay; each worker takes its ROS domains from its own
# share (test/conftest.py)
JOBS ?= 4
PYTEST := $(PY) -m pytest -q -rs -n $(JOBS) --dist loadgroup

.PHONY: demo simulate test test-fast bench venv clean

venv: $(VENV)/.installed

$(VENV)/.installed: requirements.txt requirements-test.txt $(SOURCES)
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r requirements-test.txt
	$(PY) -m pip install -q --no-deps --force-reinstall .
	@# compile the kernels into numba's cache once, for the installed package and for this source
	@# tree (what the tests' node processes import): else every process of a first team compiles
	@# them at the same moment
	@tmp=$$(mktemp -d) && for path in '' $(CURDIR); do \
	    (cd $$tmp && PYTHONPATH=$$path $(abspath $(PY)) -m multiagent_ptc.cli simulate \
	        $(CURDIR)/config/paper.yaml --no-figures --set simulation.horizon=0.01 --out out \
	        >/dev/null) || exit 1; done; rm -rf $$tmp
	@touch $@

# the main job: the paper's team as 5 ROS 2 processes (leader, 3 followers, recorder), recorded to
# bags/<run>/, scored from the bag (metrics + figures in $(OUT)); then the trigger comparison in process
demo: venv
	VIRTUAL_ENV=$(abspath $(VENV)) scripts/launch_team.sh config/paper.yaml --out $(OUT)
	$(VENV)/bin/multiagent-ptc compare config/paper.yaml --out $(OUT)/compare

simulate: venv
	$(VENV)/bin/multiagent-ptc simulate config/paper.yaml --out $(OUT)/simulated

# one run of the whole suite beside two busy loops (a loaded CI box, a laptop with a browser open;
# those already running count: test/conftest.py), the realtime tests on one worker, one after
# another, beside the other workers' tests (their control loops run at SCHED_FIFO where permitted:
# realtime_priority, docs/nodes.md)
test: venv
	$(PYTEST) --durations=10 --cpu-hogs 2 test

# the unit tests only (under a minute): no node processes, no root, nothing slower than ~1 s
test-fast: venv
	$(PY) -m pytest -q -m "not slow" test

# every benchmark, each prints its table and writes benchmarks/results/<name>.json (~25 min on 2 cores;
# the lossy ones need root and nftables and say so otherwise)
bench: venv
	$(PY) benchmarks/core_speed.py
	VIRTUAL_ENV=$(abspath $(VENV)) $(PY) benchmarks/lockstep_speed.py
	VIRTUAL_ENV=$(abspath $(VENV)) $(PY) benchmarks/lockstep_speed.py --hosts 1
	$(PY) benchmarks/ceiling.py
	$(PY) benchmarks/ceiling.py --sizes 10,30 --steps 2000
	VIRTUAL_ENV=$(abspath $(VENV)) $(PY) benchmarks/scale_speed.py --hosts 0,2
	$(PY) benchmarks/trigger_study.py
	VIRTUAL_ENV=$(abspath $(VENV)) $(PY) benchmarks/restart.py
	VIRTUAL_ENV=$(abspath $(VENV)) $(PY) benchmarks/realtime.py --repeat 3
	-VIRTUAL_ENV=$(abspath $(VENV)) $(PY) benchmarks/lossy_latency.py
	-VIRTUAL_ENV=$(abspath $(VENV)) $(PY) benchmarks/lossy_team.py

clean:
	rm -rf $(VENV) out build *.egg-info
