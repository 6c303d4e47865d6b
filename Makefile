# `make run`: set up, then the default job (stage=all, FluidPour, small scale, CPU).
# `make test`: set up, then the test suite (what CI runs).
VENV ?= $(HOME)/.venvs/intphys
PY := $(VENV)/bin/python
export INTPHYS_VENV := $(VENV)

.PHONY: setup run test bench docs-figures
setup:
	@bash scripts/setup.sh

run: setup
	$(PY) run.py $(ARGS)

test: setup
	$(PY) -m pytest -q $(ARGS)

bench: setup
	$(PY) -m benchmarks.bench_generate $(ARGS)

# Pictures in docs/ (each made by a command; see docs/simulation.md).
docs-figures: setup
	$(PY) -m intphys.render.figures
