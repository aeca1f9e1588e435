# qprover: the two set-up commands are `make run` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: run test lint typecheck docs bench coverage clean clean-cache

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

# compare's exit code (planar_sim.jobs.compare_job; docs/user-guide.md, exit codes): 0 when
# every stack ran to its duration, stable or not (on the paper's bend the baseline is
# `unstable`, `partial` false: still 0); 1 when a run stopped early (diverged, its log
# `partial` true, or failed before two control steps); 2 invalid input; 130 Ctrl-C. Exit 1
# is a result too (comparison.json says which stack), so `make run` reports it and passes.
run: $(STAMP)
	@$(BIN)/qprover compare paper-right-bend --out results/paper-right-bend; rc=$$?; \
	if [ $$rc -eq 1 ]; then echo "make run: a run stopped early (exit 1): see results/paper-right-bend/comparison.json"; exit 0; fi; \
	exit $$rc

test: $(STAMP)
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check src planar_sim analysis tests benchmarks tools
	$(BIN)/mypy

docs: $(STAMP)
	$(BIN)/mkdocs build --strict

# Line and branch coverage of the whole suite (settings: pyproject's [tool.coverage]);
# `make coverage TESTS=tests/test_registry.py` for part of it.
TESTS ?=
coverage: $(STAMP)
	$(BIN)/python -m coverage erase
	$(BIN)/python -m coverage run -m pytest -q -p no:cacheprovider $(TESTS)
	$(BIN)/python -m coverage combine --quiet
	$(BIN)/python -m coverage report

bench: $(STAMP)
	for b in benchmarks/bench_*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

# The kernels' caches are keyed on the sources (qprover.compiled): each edit leaves the
# folder of the old sources behind. This removes the in-tree ones (and numba's loose files).
clean-cache:
	find src planar_sim analysis -name '*.nbi' -delete -o -name '*.nbc' -delete
	find src planar_sim analysis -type d -path '*/__pycache__/numba' -prune -exec rm -rf {} +

clean:
	rm -rf $(VENV) site results .pytest_cache .hypothesis .coverage .coverage.*
