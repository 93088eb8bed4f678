# Two commands on a fresh machine:  `make serve`  and  `make test`.
PY      ?= python3
VENV    ?= .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed

.PHONY: serve test test-fast test-slow services lint install bench clean pins stack durations

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

serve: $(STAMP)
	$(BIN)/refbike serve --demo

# The whole suite in one run shared out over PYTEST_WORKERS processes, longest groups first
# (tests/conftest.py says how): the slow numerical cases (blind diagnoses) start first and the
# short tests fill in around them. test-fast / test-slow: either half alone.
# One test: $(BIN)/python -m pytest -k NAME
# Three workers on two cores: much of the suite waits rather than computes (the simulated bike's
# trials run in real time, pages wait on the browser, the fault tests on their timeouts), and the
# third worker computes meanwhile. One BLAS thread per test process: BLAS threads of several
# workers on two cores only contend (a blind diagnosis took about 10 % less CPU with one).
PYTEST_WORKERS ?= 3
PYTEST := OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 $(BIN)/python -m pytest -n $(PYTEST_WORKERS) --dist loadgroup --no-loadscope-reorder

test: $(STAMP) services
	$(PYTEST)

test-fast: $(STAMP) services
	$(PYTEST) -m "not slow"

test-slow: $(STAMP) services
	$(PYTEST) -m slow

# the last run's test durations (.pytest_cache) into tests/durations.json, the order a fresh clone
# hands the groups out in (tests/conftest.py); run after a quiet `make test`
durations:
	$(BIN)/python -c "import json, pathlib; d = json.loads(pathlib.Path('.pytest_cache/v/refbike/durations').read_text()); pathlib.Path('tests/durations.json').write_text(json.dumps({k: round(v, 2) for k, v in sorted(d.items())}, indent=0) + chr(10))"

# scripts/stack-smoke.sh (the compose services natively, minutes): selected only by -m stack
stack: $(STAMP) services
	$(BIN)/python -m pytest -m stack tests/deploy

services:
	bash scripts/ensure-services.sh
	bash scripts/ensure-browser.sh

# ruff (configured in pyproject.toml) on the files that are clean so far; the rest of the tree
# joins as it is cleaned (`$(BIN)/ruff check .` shows what remains)
LINT_PATHS ?= .

lint: $(STAMP)
	$(BIN)/ruff check $(LINT_PATHS)

bench: $(STAMP)
	$(BIN)/pip install --quiet -e '.[test,bench]'
	for b in bench/bench_*.py; do $(BIN)/python $$b || exit 1; done

# newest releases into pyproject.toml's pins (lines marked "hold:" stay), then reinstall; run make test after
pins:
	$(PY) scripts/refresh-pins.py
	$(MAKE) install

clean:
	rm -rf $(VENV) .pytest_cache
