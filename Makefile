# The two commands a newcomer needs: `make demo` (main job) and `make test` (test suite).
# Both create .venv with the machine's python3 when it is missing and install the package.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-test
DOCS_STAMP := $(VENV)/.installed-docs
CHROMIUM ?= /usr/bin/chromium

.PHONY: demo test lint bench docs clean venv notebooks

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --upgrade pip >/dev/null

$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install -e '.[test,dev]'
	touch $(STAMP)

$(DOCS_STAMP): pyproject.toml $(STAMP)
	$(PY) -m pip install -e '.[docs]'
	touch $(DOCS_STAMP)

venv: $(STAMP)

# The tutorials as Jupyter notebooks (docs/install.md): Jupyter, the docs stack, notebooks/*.ipynb
notebooks: $(DOCS_STAMP)
	$(PY) -m pip install 'jupyterlab>=4'
	$(PY) tools/notebooks.py notebooks

demo: $(STAMP)
	MPLBACKEND=Agg $(PY) examples/optimal_topology.py

# the suite on every core (at most 4 workers: pytest-xdist); `pytest -rs` alone runs it serially
test: $(STAMP)
	MPLBACKEND=Agg $(PY) -m pytest -rs -n auto --maxprocesses=4

lint: $(STAMP)
	$(PY) -m ruff check platoon_design tests examples benchmarks tools docs/_ext
	$(PY) -m ruff format --check platoon_design tests examples benchmarks tools docs/_ext

bench: $(STAMP)
	for b in benchmarks/bench_*.py; do echo "== $$b"; MPLBACKEND=Agg $(PY) $$b || exit 1; done

# The site, into docs/_build/html: a fresh build (-E) executes every notebook; warnings are
# errors and a failing cell fails the build. Chromium is only needed by the tests that open
# the built pages (tests/test_docs.py); it is installed here when missing (Debian, as root).
docs: $(DOCS_STAMP)
	@if [ ! -x $(CHROMIUM) ]; then \
		echo "chromium missing: apt-get install -y chromium"; \
		(apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y chromium) \
			|| echo "WARNING: could not install chromium; the browser test of the docs will fail"; \
	fi
	rm -rf docs/_build/html docs/api
	$(PY) -m sphinx -E -W --keep-going -b html docs docs/_build/html
	@$(PY) -c "import json; r = json.load(open('docs/_build/html/_build_report.json')); \
		print('docs built in %.0f s;' % r['build_seconds'], ', '.join('%s %.1f s' % (k, v['runtime']) for k, v in sorted(r['notebooks'].items())))"

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache docs/_build
