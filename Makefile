# Every target bootstraps .venv itself, so each README command works alone on
# a fresh clone. The stamp makes `make venv` a no-op when pyproject.toml has
# not changed since the last install.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: venv run test lint bench clean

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

test: venv lint
	$(BIN)/python -m pytest

bench: venv
	$(BIN)/influence bench sim --json
	$(BIN)/influence bench planner --json
	$(BIN)/influence bench server --json

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis build *.egg-info
