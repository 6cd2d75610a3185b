# Two commands on a fresh machine: `make demo` and `make test`. Both build .venv from nothing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint fuzz bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test,peers]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/merit demo

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

test: lint
	$(BIN)/python -m pytest

# The long schemathesis run (make test runs a small one): about 11 operations x 2 modes x 500.
fuzz: $(STAMP)
	$(BIN)/merit bench fuzz --examples 500

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
