# Two entry points that work on a fresh machine (see README.md):
#   make reproduce   sets up .venv on first use and regenerates the paper's simulation study
#   make test        sets up .venv on first use and runs the test suite
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
OUT    ?= results/paper
# make test: the suite on TEST_WORKERS pytest-xdist workers (0: one process, as plain pytest);
# each test file runs whole in one worker, long files first (tests/conftest.py, which also
# fills the kernel cache once before the workers start)
TEST_WORKERS ?= 2

.PHONY: venv reproduce test lint bench docs docs-check clean

$(BIN)/ehss: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	@touch $(BIN)/ehss

venv: $(BIN)/ehss

reproduce: venv
	$(BIN)/ehss reproduce --out $(OUT) --overwrite

test: venv
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadgroup --no-loadscope-reorder

lint: venv
	$(BIN)/ruff check src tests benchmarks

bench: venv
	$(BIN)/python benchmarks/bench_single.py

# make docs: the site into docs/_build/html (Sphinx, -W: a warning fails the build; -n: every
# cross-reference into ehss must resolve; the gallery and tutorials run); then its internal
# links and images are checked (docs/_ext/checklinks.py). Installs the 'docs' extra on first use.
# (a stamp of its own: sphinx itself also comes with the test extras, through numpydoc)
DOCS_STAMP := $(VENV)/.docs-extra

$(DOCS_STAMP): pyproject.toml | $(BIN)/ehss
	$(BIN)/python -m pip install --quiet -e '.[dev,docs]'
	@touch $@

docs: $(DOCS_STAMP)
	$(BIN)/sphinx-build -W --keep-going -n -b html docs docs/_build/html
	$(BIN)/python docs/_ext/checklinks.py docs/_build/html

clean:
	rm -rf $(VENV) build dist src/*.egg-info docs/_build docs/auto_examples \
	       docs/auto_tutorials docs/reference/generated docs/sg_execution_times.rst
