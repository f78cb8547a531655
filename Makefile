# Set-up is two commands on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
TEST_STAMP := $(VENV)/.installed-test

.PHONY: demo test bench lint venv clean fuzz mutate

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q -e .
	touch $@

$(TEST_STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q -e '.[test]'
	touch $@ $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/mavplan demo

lint: $(TEST_STAMP)
	$(BIN)/ruff check mission_planner mavlink_bridge sitl mavplan tests benchmarks tools
	$(BIN)/mypy mission_planner mavlink_bridge sitl mavplan tools

test: $(TEST_STAMP)
	$(MAKE) lint
	$(BIN)/python -m pytest -q -n 2 --dist loadgroup

bench: $(TEST_STAMP)
	$(BIN)/python -m benchmarks

# Coverage-guided fuzzing of every parser and network input (docs/testing.md, Fuzzing):
# FUZZ_S seconds per target; `make test` runs a 2 s pass of each.
FUZZ_S ?= 60
fuzz: $(TEST_STAMP)
	$(BIN)/python -m tests.fuzz.run --seconds $(FUZZ_S)

# Mutation testing (slow, not part of `make test`): MODULES=... to pick (e.g. `listed`,
# `habitat sweep`); docs/testing.md has the scores.
MODULES ?=
mutate: $(TEST_STAMP)
	nice -n 19 $(BIN)/python tools/mutate.py $(MODULES) --json .mutation/scores.json

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .mypy_cache .ruff_cache .mutation mutants
