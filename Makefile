# Two entry points that work on a fresh machine (see README.md):
#   make reproduce   sets up .venv on first use and regenerates the paper's simulation study
#   make test        sets up .venv on first use and runs the test suite
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
OUT    ?= results/paper

.PHONY: venv reproduce test lint bench clean

$(BIN)/ehss: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	@touch $(BIN)/ehss

venv: $(BIN)/ehss

reproduce: venv
	$(BIN)/ehss reproduce --out $(OUT) --overwrite

test: venv
	$(BIN)/python -m pytest -q

lint: venv
	$(BIN)/ruff check src tests benchmarks

bench: venv
	$(BIN)/python benchmarks/bench_single.py

clean:
	rm -rf $(VENV) build dist src/*.egg-info
