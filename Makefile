# Two targets a fresh machine needs: `make grip` (the main job) and `make test`.
# Each creates .venv and installs the package (with its test and docs extras) on first use, from the
# locked, tested versions in requirements/locked.txt: a new release upstream changes nothing
# here until `make lock` takes it on purpose. pyproject.toml keeps the ranges for library
# users; `make test-newest` (CI) runs the suite on the newest releases they allow, and
# `make test-oldest` (CI) on the oldest supported MuJoCo (requirements/oldest.txt).
PYTHON ?= python3
# Off-screen rendering through Mesa's EGL unless told otherwise (mujoco picks its GL backend
# once per process: a test that imports it first would otherwise fix it to a display's).
export MUJOCO_GL ?= egl
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
LOCK := requirements/locked.txt
# The suite on every core (pytest-xdist), a test file to a worker: the tests of one file
# share their module's fixtures and caches; PYTEST_PARALLEL= runs it in one process.
export PYTEST_PARALLEL ?= -n auto --dist loadfile
OLDEST := requirements/oldest.txt

.PHONY: grip test lint bench reproduce docs lock test-newest test-oldest clean

$(STAMP): pyproject.toml $(LOCK)
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet -c $(LOCK) --upgrade pip
	$(PY) -m pip install --quiet -c $(LOCK) -e '.[test,docs]'
	touch $(STAMP)

grip: $(STAMP)
	$(PY) scripts/grip.py --object soft

test: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m pytest -q $(PYTEST_PARALLEL)

bench: $(STAMP)
	$(PY) -m pip install --quiet -c $(LOCK) -e '.[bench]'  # the LTI peer: python-control, pyswarms
	$(PY) scripts/bench.py

reproduce: $(STAMP)
	$(PY) scripts/reproduce_paper.py

# The documentation site into site/ (make test builds it too, strictly, in
# tests/test_docs.py; open site/index.html, or run .venv/bin/mkdocs serve).
docs: $(STAMP)
	$(PY) -m mkdocs build --strict

# Resolve the newest releases the ranges allow (every extra) into the lock, and the oldest
# supported MuJoCo into its own; diff them, then pin the summaries under each version
# (python tests/test_pinned.py in each venv) if they moved.
lock:
	bash .ci/lock $(PYTHON) $(LOCK) '.[test,bench,docs]'
	bash .ci/lock $(PYTHON) $(OLDEST) '.[test,docs]' requirements/oldest.in

# The suite on the newest releases (no lock) and on the oldest supported MuJoCo, each in a
# fresh venv of its own; a failure names the versions that differ from the lock.
test-newest:
	bash .ci/suite .venv-newest $(PYTHON) $(LOCK)
test-oldest:
	bash .ci/suite .venv-oldest $(PYTHON) $(LOCK) $(OLDEST)

clean:
	rm -rf $(VENV) .venv-newest .venv-oldest .venv-lock build site *.egg-info .pytest_cache .ruff_cache
