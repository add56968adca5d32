PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# The packages' folders: a file added to or removed from one changes its time, and the
# editable install links the files anew.
PACKAGE_DIRS := tsmrpm benchmark benchmark/diagnostics sim assets $(wildcard assets/*/) configs

.PHONY: install test bench docs lint typecheck clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

# A strict editable install: build/__editable__.* mirrors the installed layout with links to
# the checkout's files, so go-to-definition and type checkers follow `tsmrpm_bench` imports.
# tsmrpm/__init__.py holds the version the installed metadata records.
$(STAMP): $(BIN)/python pyproject.toml tsmrpm/__init__.py $(PACKAGE_DIRS)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[bench,dask,gym,test,docs,dev]' \
		--config-settings editable_mode=strict
	touch $(STAMP)

install: $(STAMP)

test: install
	$(BIN)/ruff check .
	$(BIN)/mypy
	$(BIN)/python -m pytest
	$(BIN)/mkdocs build --strict --quiet --site-dir build/site

bench: install
	$(BIN)/tsmrpm-bench run --config paper --out results/paper --resume

docs: install
	$(BIN)/mkdocs build --strict --site-dir build/site
	@echo "The site is in build/site (index.html); \`$(BIN)/mkdocs serve\` serves it live."

# mypy follows `tsmrpm_bench` through the strict editable install.
lint: install
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

typecheck: install
	$(BIN)/mypy

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .ruff_cache .mypy_cache
