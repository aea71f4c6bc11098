# Two commands for a newcomer: `make demo` (the main job) and `make test` (the tests).
# Both bootstrap .venv with a Python >= 3.12 on first use.
# The main job: collect human demos -> prepare -> lerobot-train -> grid-eval Franka + Kinova.
# RUNS=runs/main and DEMO_FLAGS (e.g. --train-steps 2000 --resume) can be overridden.

VENV    := .venv
PY      := $(VENV)/bin/python
STAMP   := $(VENV)/.installed
PYTEST_FLAGS ?=
RUNS    ?= runs/main
DEMO_FLAGS ?=

.PHONY: demo demo-synthetic test test-slow bench venv clean

$(STAMP): pyproject.toml
	@python_bin=$$(scripts/find_python.sh) || exit 1; \
	  echo "Creating $(VENV) with $$python_bin"; \
	  [ -x $(PY) ] || $$python_bin -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test]"
	@touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(VENV)/bin/lerobot-particle pipeline --output $(RUNS) $(DEMO_FLAGS)

demo-synthetic: $(STAMP)
	$(VENV)/bin/lerobot-particle demo

test: $(STAMP)
	$(PY) -m pytest -m "not slow" $(PYTEST_FLAGS)

test-slow: $(STAMP)
	$(PY) -m pytest -m slow $(PYTEST_FLAGS)

bench: $(STAMP)
	$(PY) benchmarks/bench_planning.py
	$(PY) benchmarks/bench_policy.py --threads 1 --sizes cpu
	MUJOCO_GL=$${MUJOCO_GL:-egl} $(PY) benchmarks/bench_data.py

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis *.egg-info
