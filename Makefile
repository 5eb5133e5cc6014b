# tractor_pitch_ros: `make demo` and `make test` set up what they need, then run.
# Both are idempotent: the virtual environment is rebuilt only when the pins change.

VENV   ?= .venv
PYTHON ?= python3
PY      = $(VENV)/bin/python
STAMP   = $(VENV)/.installed
OUT    ?= out

# DDS never leaves loopback; every run gets its own domain (overridable from the shell).
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= $(shell $(PYTHON) -c 'import os; print(os.getpid() % 90 + 10)')
export RMW_IMPLEMENTATION ?= rmw_fastrtps_cpp
export PYTHONDONTWRITEBYTECODE := 1
export MPLBACKEND := Agg

.PHONY: all venv demo test unit colcon bench lint clean

all: test

$(STAMP): requirements.txt constraints.txt setup.py setup.cfg
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --upgrade pip
	$(VENV)/bin/pip install --quiet -r requirements.txt -c constraints.txt
	$(VENV)/bin/pip install --quiet --no-deps --no-build-isolation -e .
	touch $(VENV)/COLCON_IGNORE
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(PY) -m tractor_pitch_ros.demo --out $(OUT)/demo

# The unit, integration and lint tests (PyPI route), then the ROS route (colcon).
test: unit colcon

unit: $(STAMP)
	$(PY) -m pytest test

colcon: $(STAMP)
	rm -rf .colcon/build/tractor_pitch_ros .colcon/install/tractor_pitch_ros
	. $(VENV)/bin/activate && colcon --log-base .colcon/log build --base-paths . \
	    --build-base .colcon/build --install-base .colcon/install
	. $(VENV)/bin/activate && colcon --log-base .colcon/log test --base-paths . \
	    --build-base .colcon/build --install-base .colcon/install --event-handlers console_direct- \
	    --pytest-args -m 'not slow and not ros' -q
	. $(VENV)/bin/activate && colcon test-result --test-result-base .colcon/build --verbose

bench: $(STAMP)
	@for script in bench/bench_*.py; do echo "== $$script"; $(PY) $$script || exit 1; done

lint: $(STAMP)
	$(PY) -m pytest test/test_flake8.py test/test_pep257.py

clean:
	rm -rf .colcon $(OUT) .pytest_cache
