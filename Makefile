# neuralpd: the README's two commands are `make run` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
CONFIG ?= configs/rose.yaml

.PHONY: setup run test bench clean-cache clean

setup: $(STAMP)

# Re-installs only when pyproject.toml changes; the package is installed editable.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $(STAMP)

run: setup
	$(BIN)/neuralpd run $(CONFIG)

test: setup
	$(BIN)/python -m pytest -q

bench: setup
	$(BIN)/python benchmarks/bench_loop.py

# numba's compiled closed loop, keyed on a hash of the source (neuralpd_cli/_numba_cache.py)
clean-cache:
	rm -rf $${XDG_CACHE_HOME:-$$HOME/.cache}/neuralpd

clean: clean-cache
	rm -rf $(VENV) .pytest_cache *.egg-info
