# The two commands a newcomer needs: `make demo` (main job) and `make test` (test suite).
# Both create .venv with the machine's python3 when it is missing and install the package.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-test

.PHONY: demo test lint bench docs clean venv

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --upgrade pip >/dev/null

$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install -e '.[test,dev]'
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	MPLBACKEND=Agg $(PY) examples/reproduce_paper.py

test: $(STAMP)
	MPLBACKEND=Agg $(PY) -m pytest -rs

lint: $(STAMP)
	$(PY) -m ruff check platoon_design tests examples benchmarks

bench: $(STAMP)
	$(PY) benchmarks/bench_design.py

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache docs/_build
