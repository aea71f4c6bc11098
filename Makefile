# Two commands for a newcomer: `make demo` (the main job) and `make test` (the tests).
# Both bootstrap .venv with a Python >= 3.12 on first use.

VENV    := .venv
PY      := $(VENV)/bin/python
STAMP   := $(VENV)/.installed
PYTEST_FLAGS ?=

.PHONY: demo test test-slow bench venv clean

$(STAMP): pyproject.toml
	@python_bin=$$(scripts/find_python.sh) || exit 1; \
	  echo "Creating $(VENV) with $$python_bin"; \
	  [ -x $(PY) ] || $$python_bin -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test]"
	@touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/lerobot-particle demo

test: $(STAMP)
	$(PY) -m pytest -m "not slow" $(PYTEST_FLAGS)

test-slow: $(STAMP)
	$(PY) -m pytest -m slow $(PYTEST_FLAGS)

bench: $(STAMP)
	$(PY) benchmarks/bench_planning.py

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis *.egg-info
