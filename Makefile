# shimmy: every target sets up the virtual environment it needs on a fresh machine.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
CONFIGS := paper-undamped paper-damped

.PHONY: setup test study chart benchmark lint clean

$(BIN)/shimmy: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[test]'
	touch $@

setup: $(BIN)/shimmy

test: setup
	$(BIN)/pytest -q

# The default study: everything the pipeline can do so far, for both paper configurations.
study: chart

chart: setup
	for c in $(CONFIGS); do $(BIN)/shimmy chart --config configs/$$c.toml || exit 1; done

benchmark: setup
	$(BIN)/python benchmarks/bench_chart.py
	$(BIN)/python benchmarks/bench_simulate.py

lint: setup
	$(BIN)/ruff check shimmy_cli tests benchmarks

clean:
	rm -rf data/results data/cache
