# Two commands on a fresh machine: `make demo` and `make test`. Both build .venv from nothing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint docs docs-build install fuzz bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[server,worker,dashboard,bench,test,docs,peers,optuna,ray]'
	touch $(STAMP)

# How to reach `merit` afterwards: printed by `make demo` and `make test`.
USAGE := echo "merit is in $(VENV)/bin: run '. $(VENV)/bin/activate' (this shell) or '$(BIN)/merit ...'; 'make install' links it into ~/.local/bin"

demo: $(STAMP)
	@$(USAGE)
	$(BIN)/merit demo

# pipx-style: a link to the environment's `merit` in $(PREFIX)/bin (default ~/.local/bin).
PREFIX ?= $(HOME)/.local
install: $(STAMP)
	mkdir -p $(PREFIX)/bin
	ln -sf $(abspath $(BIN))/merit $(PREFIX)/bin/merit
	@echo "linked $(PREFIX)/bin/merit -> $(abspath $(BIN))/merit (is $(PREFIX)/bin on your PATH?)"

# The documentation site: served with live reload, or built strictly (every warning an error).
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs serve --dev-addr 127.0.0.1:8001

docs-build: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --site-dir $${TMPDIR:-/tmp}/merit-site

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/lint-imports

test: lint docs-build
	@$(BIN)/python -m pytest; status=$$?; $(USAGE); exit $$status

# The long schemathesis run (make test runs a small one): about 11 operations x 2 modes x 500.
fuzz: $(STAMP)
	$(BIN)/merit bench fuzz --examples 500

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache
