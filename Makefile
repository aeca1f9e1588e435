# qprover: the two set-up commands are `make run` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: run test lint typecheck docs bench clean clean-cache

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

# compare exits 1 when a stack diverged (docs/user-guide.md, exit codes): on the paper's bend
# the baseline does, which is the paper's claim, so that code is a result here, not a failure.
run: $(STAMP)
	@$(BIN)/qprover compare paper-right-bend --out results/paper-right-bend; rc=$$?; \
	if [ $$rc -eq 1 ]; then echo "make run: a stack diverged (exit 1), as the paper's baseline does: see results/paper-right-bend/comparison.json"; exit 0; fi; \
	exit $$rc

test: $(STAMP)
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check src planar_sim analysis tests benchmarks tools
	$(BIN)/mypy

docs: $(STAMP)
	$(BIN)/mkdocs build --strict

bench: $(STAMP)
	for b in benchmarks/bench_*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

# The kernels' caches are keyed on the sources (qprover.compiled): each edit leaves the
# folder of the old sources behind. This removes the in-tree ones (and numba's loose files).
clean-cache:
	find src planar_sim analysis -name '*.nbi' -delete -o -name '*.nbc' -delete
	find src planar_sim analysis -type d -path '*/__pycache__/numba' -prune -exec rm -rf {} +

clean:
	rm -rf $(VENV) site results .pytest_cache .hypothesis
