# `make run`: set up, then the default job (stage=all, FluidPour, small scale, CPU).
# `make test`: set up, then the lint (ruff, rules in pyproject.toml) and the test suite (what CI runs).
VENV ?= $(HOME)/.venvs/intphys
PY := $(VENV)/bin/python
export INTPHYS_VENV := $(VENV)

.PHONY: setup run test bench docs-figures
setup:
	@bash scripts/setup.sh

run: setup
	$(PY) run.py $(ARGS)

# One pytest-xdist worker per core; tests that share a Genesis-made dataset stay in one
# worker (xdist_group marks). TEST_WORKERS=0 runs them in this process, one at a time.
TEST_WORKERS ?= auto
test: setup
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadgroup $(ARGS)

bench: setup
	$(PY) -m benchmarks.bench_generate $(ARGS)

# Pictures in docs/ (each made by a command; see docs/simulation.md, docs/perception.md).
docs-figures: setup
	$(PY) -m scripts.scene_figures
	for sc in fluid_pour fluid_cube_shake granular_push; do \
	  for st in generate perception points; do $(PY) run.py stage=$$st scenario=$$sc || exit 1; done; \
	  $(PY) -m scripts.perception_figures scenario=$$sc || exit 1; \
	done
