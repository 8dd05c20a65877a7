# The two commands: `make run` and `make test`. Everything else is optional.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: run test lint bench clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

$(STAMP): $(PY) pyproject.toml
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

## make run: set up .venv and start the product on its embedded default
run: $(STAMP)
	$(VENV)/bin/photocollage serve

## make test: set up .venv and run every test (and the lint/import contracts)
test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/lint-imports
	$(PY) -m pytest

## make bench: benchmarks on demand (never part of the tests)
bench: $(STAMP)
	$(PY) bench/bench_index.py $(BENCH_ARGS)
	$(PY) bench/bench_collage.py $(BENCH_ARGS)
	$(PY) bench/bench_service.py $(BENCH_ARGS)

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
