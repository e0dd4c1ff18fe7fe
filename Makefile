# gridfuse: every target sets itself up from nothing.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP_DEMO := $(VENV)/.installed-demo
STAMP_TEST := $(VENV)/.installed-test
STAMP_BENCH := $(VENV)/.installed-bench
export NUMBA_CACHE_DIR ?= $(CURDIR)/.numba_cache

.PHONY: demo test bench lint clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip

$(STAMP_DEMO): pyproject.toml | $(PY)
	$(PY) -m pip install -q -e .
	touch $@

$(STAMP_TEST): pyproject.toml | $(PY)
	$(PY) -m pip install -q -e '.[test]'
	touch $@ $(STAMP_DEMO)

# the bench extra (OctoMap, the peer of bench_octomap); bench_octomap says so if it is absent
$(STAMP_BENCH): pyproject.toml | $(PY)
	$(PY) -m pip install -q -e '.[bench]' || $(PY) -m pip install -q -e .
	touch $@ $(STAMP_DEMO)

demo: $(STAMP_DEMO)
	$(VENV)/bin/gridfuse run pipelines/cylinder.yaml --png runs/png --overwrite

test: $(STAMP_TEST)
	$(VENV)/bin/ruff check framework plugins tests benchmarks
	$(PY) -m pytest -q

bench: $(STAMP_BENCH)
	$(PY) benchmarks/run.py

clean:
	rm -rf $(VENV) runs .numba_cache
