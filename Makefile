# The README's two commands. Both set up first (tools/setup.sh is idempotent).
PY := .venv/bin/python
ARGS ?=

.PHONY: setup run test lint

setup:
	@bash tools/setup.sh

## Set up if needed, then run the default experiment (extra Hydra overrides: make run ARGS="task=...").
run: setup
	$(PY) tools/run.py $(ARGS)

## Set up if needed, then run the default test suite and ruff.
test: setup
	$(PY) -m pytest $(ARGS)
	.venv/bin/ruff check .

lint: setup
	.venv/bin/ruff check .
