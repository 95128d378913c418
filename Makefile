# Every target bootstraps .venv itself, so each README command works alone on
# a fresh clone. The stamp makes `make venv` a no-op when pyproject.toml has
# not changed since the last install.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

CHROMIUM := /usr/bin/chromium
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: venv run test lint bench clean chromium

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

run: venv
	$(BIN)/influence serve

lint: venv
	$(BIN)/ruff check server analysis bench tests migrations
	$(BIN)/ruff format --check server analysis bench tests migrations

# The browser tests drive Debian's Chromium; Playwright never downloads one.
chromium:
	@test -x $(CHROMIUM) || { echo "installing Debian's chromium for the browser tests"; \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq chromium >/dev/null; }

test: venv lint chromium
	$(BIN)/python -m pytest

bench: venv
	$(BIN)/influence bench sim --json
	$(BIN)/influence bench planner --json
	$(BIN)/influence bench simulate --json
	$(BIN)/influence bench server --json
	$(BIN)/influence bench realtime --json

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis build *.egg-info test-output
