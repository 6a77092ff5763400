# Two commands set everything up on a fresh machine:
#   make demo   - install, then run one complete handover (handover-drake simulate)
#   make test   - install, then run the test suite (which builds the docs too)
# and two more keep the documentation's numbers honest:
#   make results - re-measure: the paper's evaluations, every preset, the benchmarks
#   make docs    - the generated pages, then the site (docs/_build/html), offline
VENV    ?= .venv
PY      := $(VENV)/bin/python
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
JOBS    ?= 2

.PHONY: install system-packages demo test test-all lint bench clean bad-input-table docs results

install: system-packages $(STAMP)

# Debian packages, each installed only when missing (so this is quick and idempotent):
# Graphviz's `dot` renders the diagram; Chromium runs the browser tests of the HTML pages
# (tests/test_browser_pages.py, which skip, saying why, where it cannot be installed).
system-packages:
	@command -v dot >/dev/null 2>&1 || { \
	  echo "Graphviz 'dot' not found: installing it with apt-get"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq graphviz >/dev/null; }
	@command -v chromium >/dev/null 2>&1 || { \
	  echo "Chromium not found: installing Debian's chromium with apt-get (browser tests)"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  { $$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq chromium >/dev/null; } || \
	  echo "warning: chromium could not be installed; the browser tests will be skipped"; }

$(STAMP): pyproject.toml
	@test -x $(PY) || python3.11 -m venv $(VENV) 2>/dev/null || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[dev,docs]"
	@touch $(STAMP)

demo: install
	$(BIN)/handover-drake simulate

test: install
	$(BIN)/ruff check .
	$(BIN)/pytest -n $(JOBS) -q

test-all: install
	$(BIN)/pytest -n $(JOBS) -q -m ""

lint: install
	$(BIN)/ruff check .

bench: install
	$(PY) benchmarks/run_all.py

# The docs' generated pages (reference from the code, Results and Benchmarks from
# docs/results/*.json), then the site with warnings as errors; no network.
docs: install
	$(PY) tools/render_docs.py
	$(BIN)/sphinx-build -q -W --keep-going -b html docs docs/_build/html
	@echo "the documentation is in docs/_build/html/index.html"

# Re-measure every number the docs show: writes docs/results/*.json (stamped with the
# commit, date, CPU, cores and load), then rewrites the pages from them.
results: install
	$(PY) tools/reproduce.py
	$(PY) tools/render_docs.py

# The bad-input catalogue page (docs/reference/bad-inputs.md), from tests/bad_input_cases.py.
bad-input-table: install
	$(PY) tools/render_docs.py

clean:
	rm -rf $(VENV) out build *.egg-info .pytest_cache .ruff_cache docs/_build docs/_generated
