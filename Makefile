# Two set-up commands on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
DEMO   ?= demo-output

# Python's bytecode cache (__pycache__, git-ignored) kept even where the environment sets
# PYTHONDONTWRITEBYTECODE (container images do): the suite starts the tool in dozens of
# subprocesses and two workers, each of which would otherwise recompile the package and re-rewrite
# the tests' asserts on every run (~3 s a worker).
unexport PYTHONDONTWRITEBYTECODE

.PHONY: demo test test-slow test-avx2 typecheck docs install browser bench clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

# Re-install only when the project's metadata changes, so repeated runs are quick.
$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet -e ".[test]"
	touch $(STAMP)

install: $(STAMP)

# Debian's chromium for the browser tests (Playwright's own download does not work offline).
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
	      || echo "chromium could not be installed: browser tests will be skipped"; \
	  else echo "no root/apt-get: browser tests will be skipped unless chromium is installed"; fi; }

demo: $(STAMP)
	$(VENV)/bin/ioext demo --out $(DEMO)

# the layer contract ([tool.importlinter] in pyproject.toml) first: an upward import fails at once
# Lint (ruff, with import sorting), the layer contract (import-linter), types (mypy), then the
# suite without the tests marked slow; every one must pass.
test: $(STAMP) browser
	$(VENV)/bin/ruff check ioext_pin tests analysis docs
	$(VENV)/bin/lint-imports --no-cache
	$(VENV)/bin/mypy
	$(PY) -m pytest -n 2 -q -m "not slow"

# The tests marked slow (whole demos, long studies, the wheel in a fresh venv; CI runs them)
test-slow: $(STAMP) browser
	$(PY) -m pytest -n 2 -q -m slow

# The suite with every kernel built for AVX2 (CI runs it beside `make test` on AVX-512 machines:
# both instruction sets must pass; IOEXT_ISA is refused where the CPU cannot run it)
test-avx2: $(STAMP) browser
	IOEXT_ISA=avx2 $(PY) -m pytest -n 2 -q -m "not slow"

# mypy on the package (configuration: [tool.mypy] in pyproject.toml)
typecheck: $(STAMP)
	$(VENV)/bin/mypy

# The documentation site from docs/ into site/ (tests/test_docs.py builds it the same way)
docs: $(STAMP)
	$(VENV)/bin/mkdocs build --strict

# Each benchmark prints its figures and saves them in analysis/out/bench/<name>.txt.
bench: $(STAMP)
	@mkdir -p analysis/out/bench
	@for f in analysis/bench/bench_*.py; do echo "== $$f"; \
	  $(PY) $$f > analysis/out/bench/$$(basename $$f .py).txt.tmp || exit 1; \
	  mv analysis/out/bench/$$(basename $$f .py).txt.tmp analysis/out/bench/$$(basename $$f .py).txt; \
	  cat analysis/out/bench/$$(basename $$f .py).txt; done

clean:
	rm -rf $(VENV) $(DEMO) site .pytest_cache .mypy_cache
