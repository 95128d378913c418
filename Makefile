# Every target bootstraps .venv itself, so each README command works alone on
# a fresh clone: `make run` with what serving needs, the others with the test extras.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
# What each target needs: serving only the package, the tests and benchmarks its test
# extras. Each stamp makes its install a no-op while pyproject.toml is unchanged.
SERVE_STAMP := $(VENV)/.installed-serve
TEST_STAMP := $(VENV)/.installed-test

CHROMIUM := /usr/bin/chromium
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: venv run test test-lowest lint bench docs clean chromium postgresql

venv: $(TEST_STAMP)

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(SERVE_STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e .
	touch $@

$(TEST_STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@ $(SERVE_STAMP)

# Numba compiles the simulation's kernels once and caches them beside their source
# (server/sim/__pycache__); done here, so that neither a participant's first trial nor
# many test processes at once pay for it. A no-op in a second when the cache is fresh.
KERNELS := $(BIN)/python -m server.sim.kernels

run: $(SERVE_STAMP)
	$(KERNELS)
	$(BIN)/influence serve

# The documentation site: docs/ (mkdocs.yml) into site/, warnings (a broken link) failing it.
DOCS_STAMP := $(VENV)/.installed-docs
$(DOCS_STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[docs]'
	touch $@

docs: $(DOCS_STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet

lint: $(TEST_STAMP)
	$(BIN)/ruff check server analysis bench tests migrations
	$(BIN)/ruff format --check server analysis bench tests migrations

# The browser tests drive Debian's Chromium; Playwright never downloads one.
chromium:
	@test -x $(CHROMIUM) || { echo "installing Debian's chromium for the browser tests"; \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq chromium >/dev/null; }

# With no PostgreSQL answering at 127.0.0.1:5432, the tests start a throw-away cluster
# of their own from Debian's binaries (tests/pg_server.py); only those are needed.
postgresql:
	@ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1 || command -v initdb >/dev/null || { \
	  echo "installing Debian's postgresql for the tests"; \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq postgresql >/dev/null; }

# Four pytest-xdist workers: much of the suite waits on HTTP, child processes and Chromium,
# so four keep two cores busy. loadgroup keeps each xdist_group's tests (a module's shared,
# costly fixture) on one worker; tests/conftest.py hands out the longest tests first.
# The 25 slowest are listed after every run, to keep the suite's time in view.
PYTEST_WORKERS ?= 4
test: $(TEST_STAMP) lint chromium postgresql
	$(KERNELS)
	$(BIN)/python -m pytest -n $(PYTEST_WORKERS) --dist loadgroup --durations=25

# The lowest versions pyproject.toml declares, in a venv of their own: the unit tests
# show the lower bounds are real (uv resolves each direct dependency to its lowest).
LOWEST := .venv-lowest
UNIT_TESTS := $(addprefix tests/test_,$(addsuffix .py,belief belief_entropy dynamics geometry humans kernels learners layers \
  outcome_and_rollout planners reward_sets rewards scripted_human stats study_config \
  study_versions openapi scenarios))

test-lowest: $(TEST_STAMP)
	$(BIN)/python -m pip install --quiet uv
	rm -rf $(LOWEST)  # anew each time: versions left from an earlier run would be kept
	$(BIN)/uv venv --quiet --python $(BIN)/python $(LOWEST)
	$(BIN)/uv pip install --quiet --python $(LOWEST)/bin/python --resolution lowest-direct -e '.[test]'
	$(LOWEST)/bin/python -m pytest -p no:cacheprovider $(UNIT_TESTS)

bench: $(TEST_STAMP)
	$(KERNELS)
	$(BIN)/influence bench sim --json
	$(BIN)/influence bench planner --json
	$(BIN)/influence bench trial --json
	$(BIN)/influence bench simulate --json
	$(BIN)/influence bench server --json
	$(BIN)/influence bench realtime --json
	$(BIN)/influence bench hosts --json
	$(BIN)/influence bench power --json

clean:
	rm -rf $(VENV) $(LOWEST) .pytest_cache .hypothesis build *.egg-info test-output site
