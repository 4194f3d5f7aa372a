# The README's two commands, and `make docs`. All set up first (tools/setup.sh is idempotent).
PY := .venv/bin/python
ARGS ?=
# pytest-xdist workers: one per core of the 2-core CI machine; a module's tests stay on one worker (their
# module-scoped fixtures, e.g. a collected dataset, are built once). TEST_WORKERS=0 runs in this process.
TEST_WORKERS ?= 2

.PHONY: setup run test lint docs

setup:
	@bash tools/setup.sh

## Set up if needed, then run the default experiment (extra Hydra overrides: make run ARGS="task=...").
run: setup
	$(PY) tools/run.py $(ARGS)

## Set up if needed, then run the default test suite and ruff.
test: setup
	$(PY) -m pytest -n $(TEST_WORKERS) --dist loadscope $(ARGS)
	.venv/bin/ruff check .

lint: setup
	.venv/bin/ruff check .

## Set up if needed, then build the docs site into docs/_build/html (every page afresh, warnings are errors: a
## broken link or reference, a page outside the toctree, a docstring that does not parse fail it).
docs: setup
	$(PY) -m sphinx -E -W --keep-going -q -b html docs docs/_build/html
	@echo "docs: docs/_build/html/index.html"

