# The two commands: `make run` and `make test`. Everything else is optional.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: run test browser-deps lint bench bench-load clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

$(STAMP): $(PY) pyproject.toml
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

## make run: set up .venv and start the product on its embedded default
run: $(STAMP)
	$(VENV)/bin/photocollage serve

## make test: set up .venv and run every test (and the lint/import contracts);
## under CI=true it first installs Chromium for the browser tests (browser-deps)
test: $(STAMP) $(if $(filter true,$(CI)),browser-deps)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/lint-imports
	$(PY) -m pytest

## make browser-deps: Debian's Chromium for the browser tests (tests/browser), if missing
CHROMIUM := /usr/bin/chromium
browser-deps:
	@if [ ! -x $(CHROMIUM) ]; then \
	  if [ "$$(id -u)" = 0 ]; then SUDO=; \
	  elif command -v sudo >/dev/null 2>&1; then SUDO=sudo; \
	  else echo "browser-deps: $(CHROMIUM) is missing and we are not root (no sudo)" >&2; exit 1; fi; \
	  $$SUDO apt-get update && \
	  $$SUDO env DEBIAN_FRONTEND=noninteractive \
	    apt-get install -y --no-install-recommends chromium chromium-driver; \
	fi

## make bench: benchmarks on demand (never part of the tests)
bench: $(STAMP)
	$(PY) bench/bench_index.py $(BENCH_ARGS)
	$(PY) bench/bench_collage.py $(BENCH_ARGS)
	$(PY) bench/bench_size.py $(BENCH_ARGS)
	$(PY) bench/bench_quality.py $(BENCH_ARGS)
	$(PY) bench/bench_service.py $(BENCH_ARGS)

## make bench-load: the load scripts of bench/ (the service under load; minutes, not seconds)
bench-load: $(STAMP)
	$(PY) bench/load_jobs.py $(BENCH_ARGS)
	$(PY) bench/load_api.py --api-workers 2 $(BENCH_ARGS)
	$(PY) bench/load_upload.py $(BENCH_ARGS)

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
