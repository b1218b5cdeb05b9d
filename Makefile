# Two commands do all set-up on a fresh machine:
#   make run   - the paper's experiment on the default design (writes out/run/)
#   make test  - lint, type-check and the test suite (installs what it needs)
VENV    ?= .venv
PYTHON  ?= python3
PY      := $(VENV)/bin/python
STAMP   := $(VENV)/.installed-stamp
OUT     ?= out/run

.PHONY: run test lint typecheck pytest slow bench validate compare sensitivity-doc robustness-doc system-deps firmware clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

system-deps:
	@bash scripts/install-system-deps.sh

run: $(STAMP)
	$(VENV)/bin/stewart run --out $(OUT)

test: $(STAMP) system-deps lint typecheck pytest

lint: $(STAMP)
	$(PY) -m ruff check src tests benchmarks examples

typecheck: $(STAMP)
	$(PY) -m mypy

# The suite in two parts (README, "Tests"): everything but the real-time
# pacing tests on $(PYTEST_WORKERS) pytest-xdist workers, then those alone, so
# no CPU-bound test worker shares the cores with them (only the files that
# hold a `realtime` test are collected again).  A file runs whole on one
# worker (--dist loadfile): its module fixtures (a Dask cluster, HIL builds,
# runs) are set up once, not on both.  Both parts always run; the target
# fails if either did.
PYTEST_WORKERS ?= 2
REALTIME_FILES = $(shell grep -l 'pytest.mark.realtime' tests/test_*.py)
pytest: $(STAMP)
	@rc=0; \
	$(PY) -m pytest -n $(PYTEST_WORKERS) --dist loadfile -m "not slow and not realtime" || rc=$$?; \
	$(PY) -m pytest -m "realtime and not slow" $(REALTIME_FILES) || rc=$$?; \
	exit $$rc

slow: $(STAMP) system-deps
	$(PY) -m pytest -n $(PYTEST_WORKERS) --dist loadfile -m slow
	FUZZ_SCALE=10 $(PY) -m pytest -n $(PYTEST_WORKERS) --dist worksteal tests/test_fuzz_inputs.py

validate: $(STAMP)
	$(VENV)/bin/stewart validate --out out/validate

compare: $(STAMP)
	$(VENV)/bin/stewart compare --out out/compare

# docs/sensitivity.md is regenerated here (and only here) from the shipped
# study; a stopped sweep is resumed, its finished rows kept (docs/sweeps.md)
SENS_OUT ?= out/paper-sensitivity
sensitivity-doc: $(STAMP)
	if [ -f $(SENS_OUT)/sweep.json ]; then $(VENV)/bin/stewart sweep resume $(SENS_OUT); \
	else $(VENV)/bin/stewart sweep run studies/paper-sensitivity.toml --out $(SENS_OUT); fi
	$(VENV)/bin/stewart sweep report $(SENS_OUT) --markdown docs/sensitivity.md

# docs/robustness.md: the shipped Monte Carlo of 200 uncertain plants × 2 laws
ROB_OUT ?= out/robustness
robustness-doc: $(STAMP)
	if [ -f $(ROB_OUT)/sweep.json ]; then $(VENV)/bin/stewart sweep resume $(ROB_OUT); \
	else $(VENV)/bin/stewart sweep run studies/robustness.toml --out $(ROB_OUT); fi
	$(VENV)/bin/stewart sweep report $(ROB_OUT) --markdown docs/robustness.md

bench: $(STAMP)
	bash scripts/install-system-deps.sh valgrind
	$(PY) benchmarks/run_all.py

firmware:
	$(MAKE) -C firmware/adxl335_stream

clean:
	rm -rf $(VENV) out build .pytest_cache .mypy_cache .ruff_cache
	$(MAKE) -C firmware/adxl335_stream clean || true
