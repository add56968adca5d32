PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
# Exact versions of everything installed here (see its header); `make lock` rewrites it.
CONSTRAINTS := constraints.txt
# setuptools' 20-line notice that a strict editable install uses build/__editable__.* (as
# intended, below) is left out.
PIP_INSTALL := PYTHONWARNINGS="ignore:Editable installation" \
	$(BIN)/python -m pip install --quiet --constraint $(CONSTRAINTS)
# What `make bench` needs, and what `make test` adds to it.
BENCH_EXTRAS := bench
ALL_EXTRAS := bench,dask,gym,mujoco,test,docs,dev
# The packages' folders: a file added to or removed from one changes its time, and the
# editable install links the files anew.
PACKAGE_DIRS := tsmrpm benchmark benchmark/diagnostics sim assets $(wildcard assets/*/) configs
INSTALL_INPUTS := $(VENV)/.tools pyproject.toml tsmrpm/__init__.py $(PACKAGE_DIRS)

.PHONY: install install-bench test bench docs lint typecheck lock clean

# mkdocs-material's notice of its successor, printed on every build, says nothing of the site.
export NO_MKDOCS_2_WARNING := 1

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

# The pinned pip and setuptools; the project then builds with them (no build isolation), so
# its build backend is pinned too.
$(VENV)/.tools: $(BIN)/python $(CONSTRAINTS)
	$(PIP_INSTALL) pip setuptools
	touch $@

# A strict editable install: build/__editable__.* mirrors the installed layout with links to
# the checkout's files, so go-to-definition and type checkers follow `tsmrpm_bench` imports.
# tsmrpm/__init__.py holds the version the installed metadata records.
$(VENV)/.installed-bench: $(INSTALL_INPUTS)
	$(PIP_INSTALL) --no-build-isolation -e '.[$(BENCH_EXTRAS)]' \
		--config-settings editable_mode=strict
	touch $@

$(VENV)/.installed: $(INSTALL_INPUTS)
	$(PIP_INSTALL) --no-build-isolation -e '.[$(ALL_EXTRAS)]' \
		--config-settings editable_mode=strict
	touch $@ $(VENV)/.installed-bench

install-bench: $(VENV)/.installed-bench

install: $(VENV)/.installed

test: install
	$(BIN)/ruff check .
	$(BIN)/mypy
	$(BIN)/python -m pytest
	$(BIN)/mkdocs build --strict --quiet --site-dir build/site

bench: install-bench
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

# Resolve the newest versions of everything afresh, in a scratch environment, and pin them.
lock:
	rm -rf build/lock
	$(PYTHON) -m venv build/lock
	build/lock/bin/python -m pip install --quiet --upgrade pip setuptools
	build/lock/bin/python -m pip install --quiet --no-build-isolation '.[$(ALL_EXTRAS)]'
	{ sed -n '/^#/p' $(CONSTRAINTS); build/lock/bin/python -m pip freeze --all --exclude tsmrpm; } \
		> $(CONSTRAINTS).new
	mv $(CONSTRAINTS).new $(CONSTRAINTS)
	rm -rf build/lock

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .ruff_cache .mypy_cache
