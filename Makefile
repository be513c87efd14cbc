# wmpc-fmi — every target creates .venv when it is missing and installs the project into it.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench lint venv clean fmu install-test

$(STAMP): pyproject.toml setup.py
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	# torch first: the CPU build on this disk. A looser pin pulls a multi-GB CUDA build.
	$(BIN)/pip install -q torch==2.13.0
	# the project editable, with every extra and the test tools ([dev] = [all] + pytest, ruff, build, ...)
	$(BIN)/pip install -q -e ".[dev]"
	# optional, into .deps/ (never the venv): the AVX2 BLASFEO + acados for make bench, and patchelf
	$(BIN)/python -m wmpc_fmi.common.build deps
	touch $(STAMP)

venv: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check src tests

# includes tests/test_install.py (marked install): the wheel in a fresh venv, core only, then [all]
test: $(STAMP) lint
	$(BIN)/python -m pytest -q -m "not slow"

# only the install check (WMPC_INSTALL_TEST=0 skips it inside `make test`)
install-test: $(STAMP)
	$(BIN)/python -m pytest -q -m install tests/test_install.py

demo: $(STAMP)
	$(BIN)/python -m wmpc_fmi.demo --out out/demo

bench: $(STAMP)
	$(BIN)/python -m wmpc_fmi.bench --out docs/bench

clean:
	rm -rf out build dist .pytest_cache

fmu: $(STAMP)
	$(BIN)/wmpc fmu build -o build/fmu
