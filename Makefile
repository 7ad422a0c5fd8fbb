# cdmgen developer commands. `make example` and `make test` do all set-up themselves.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
PYTHON ?= python3

.PHONY: setup system-deps example test test-long lint docs fuzz bench clean

system-deps:
	@bash .ci/system-deps

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev,docs]'
	@touch $(STAMP)

setup: system-deps $(STAMP)

# the main job on the bundled R-50 example: design + C into generated/r50_hover_lon/, then
# compile it and prove it bit-exact in closed loop
example: setup
	$(VENV)/bin/cdmgen build examples/r50_hover_lon.yaml
	$(VENV)/bin/cdmgen verify examples/r50_hover_lon.yaml

# the whole test suite, then the linters. It runs on every core (pytest-xdist; TEST_JOBS=1
# for one process): a module whose tests share one costly fixture is one xdist_group
TEST_JOBS ?= auto
test: setup
	$(PY) -m pytest -n $(TEST_JOBS) --dist loadgroup --durations=15
	$(VENV)/bin/ruff check cdmgen tests
	$(VENV)/bin/mypy

# the suite with its sampled matrices widened (every example in both types, ...): longer
test-long: setup
	CDMGEN_LONG_TESTS=1 $(PY) -m pytest -n $(TEST_JOBS) --dist loadgroup

lint: setup
	$(VENV)/bin/ruff check cdmgen tests
	$(VENV)/bin/mypy

# the manual: Sphinx (myst-parser, numpydoc) into docs/_build/html, every warning an error
# (-W --keep-going: all of them listed), nitpicky (-n: every cross-reference must resolve),
# from a fresh environment (-E: a warning of an unchanged page is not hidden by the cache).
# docs/conf.py writes the configuration reference and the API page first.
docs: setup
	$(VENV)/bin/sphinx-build -W --keep-going -n -E -q -b html docs docs/_build/html

# the benchmark of issue 4 (a few minutes per example; prints the tables, not a test)
bench: setup
	$(PY) bench/bench.py

clean:
	rm -rf build dist .pytest_cache .mypy_cache .ruff_cache docs/_build
