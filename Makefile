# The two commands: `make sim` and `make test`. Both set up .venv from PyPI when needed.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
# Test processes: the flights mostly wait on their simulated clocks, so one per core halves the wall time.
TEST_JOBS ?= auto
STAMP := $(VENV)/.installed-stamp

.PHONY: sim test lint bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

sim: $(STAMP)
	$(BIN)/pathguard sim

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -n $(TEST_JOBS)

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/pathguard bench plan --json

clean:
	rm -rf $(VENV) out .pytest_cache
