# On a fresh clone, `make demo` and `make test` are the only commands anyone needs.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DEMO_DIR ?= demo-output
EVAL_DIR ?= eval
SUITES := configs/suites

.PHONY: install test lint bench demo eval ci-suite ci-baseline clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

test: install
	$(BIN)/python -m pytest

lint: install
	$(BIN)/ruff check vtslam_cli tests

bench: install
	$(BIN)/python -m tests.bench

demo: install
	$(BIN)/vtslam demo --out $(DEMO_DIR)

# The part-A suite (the numbers the issues quote) into $(EVAL_DIR)/part-a; renders cached in $(EVAL_DIR)/.vtslam-cache
# (or $$VTSLAM_SUITE_CACHE). SUITE=part-a-cloudy runs its cloudy forward third.
SUITE ?= part-a
eval: install
	$(BIN)/vtslam evaluate suite $(SUITES)/$(SUITE).yaml -o $(EVAL_DIR)/$(SUITE)

# The CI suite against its committed baseline (what .ci/run runs after make test).
ci-suite: install
	$(BIN)/vtslam evaluate suite $(SUITES)/ci.yaml -o $(EVAL_DIR)/ci --baseline $(SUITES)/ci-baseline.json \
		--tolerance $(SUITES)/ci-tolerance.yaml

# Regenerate the CI baseline after a change meant to move the figures (review the diff before committing).
# Every run is recomputed (a run folder is fresh by its config, not by the code that made it); the renders
# come from the cache unless VTSLAM_SUITE_CACHE points elsewhere.
ci-baseline: install
	rm -rf $(EVAL_DIR)/ci-baseline
	$(BIN)/vtslam evaluate suite $(SUITES)/ci.yaml -o $(EVAL_DIR)/ci-baseline
	cp $(EVAL_DIR)/ci-baseline/suite.json $(SUITES)/ci-baseline.json

clean:
	rm -rf $(VENV) $(DEMO_DIR) $(EVAL_DIR) .pytest_cache .ruff_cache
