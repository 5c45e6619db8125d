# shimmy: every target sets up the virtual environment it needs on a fresh machine.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
CONFIGS := paper-undamped paper-damped

.PHONY: setup test study chart hopf continuation labels bistability treadmill docs benchmark lint clean

$(BIN)/shimmy: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[test]'
	touch $@

setup: $(BIN)/shimmy

test: setup
	$(BIN)/pytest -q

SHIMMY := $(BIN)/shimmy
DAMPED := --config configs/paper-damped.toml

# The default study: everything the pipeline can do so far (about 5 minutes on 2 cores).
study: chart hopf continuation labels bistability treadmill

chart: setup
	for c in $(CONFIGS); do $(SHIMMY) chart --config configs/$$c.toml || exit 1; done

hopf: chart
	for c in $(CONFIGS); do $(SHIMMY) hopf --config configs/$$c.toml || exit 1; done

continuation: hopf
	$(SHIMMY) continue $(DAMPED)
	$(SHIMMY) continue --config configs/paper-undamped.toml --caster-length 0.15 --caster-length 0.25

# Floquet multipliers, then stability labels and the nonlinear chart, for both configs.
labels: continuation
	for c in $(CONFIGS); do $(SHIMMY) floquet --config configs/$$c.toml && $(SHIMMY) label --config configs/$$c.toml || exit 1; done

# Same speed, two kicks: rest after a small one, shimmy after a large one (paper-damped).
bistability: setup
	$(SHIMMY) simulate $(DAMPED) --speed 0.62 --caster-length 0.15 --psi0 0.003 --t-end 30 \
	  --out data/results/paper-damped/bistable_small_kick.parquet
	$(SHIMMY) simulate $(DAMPED) --speed 0.62 --caster-length 0.15 --psi0 0.05 --t-end 30 \
	  --out data/results/paper-damped/bistable_large_kick.parquet

treadmill: setup
	$(SHIMMY) treadmill $(DAMPED) --caster-length 0.15 --caster-length 0.25 --v-start 0.5 --v-stop 1.2

# Figures shown in the README, copied from the study's outputs.
docs: study
	cp data/results/paper-undamped/chart.png docs/chart-paper-undamped.png
	cp data/results/paper-damped/chart.png docs/chart-paper-damped.png
	cp data/results/paper-undamped/hopf.png docs/hopf-paper-undamped.png
	cp data/results/paper-damped/hopf.png docs/hopf-paper-damped.png
	cp data/results/paper-damped/bistable_small_kick.png docs/bistable-small-kick.png
	cp data/results/paper-damped/bistable_large_kick.png docs/bistable-large-kick.png
	cp data/results/paper-damped/treadmill.png docs/treadmill-paper-damped.png
	cp data/results/paper-damped/sections.png docs/sections-paper-damped.png
	cp data/results/paper-undamped/surface.png docs/surface-paper-undamped.png

benchmark: setup
	$(BIN)/python benchmarks/bench_chart.py
	$(BIN)/python benchmarks/bench_simulate.py
	$(BIN)/python benchmarks/bench_continuation.py
	$(BIN)/python benchmarks/bench_nonlinear_chart.py

lint: setup
	$(BIN)/ruff check shimmy_cli tests benchmarks

clean:
	rm -rf data/results data/cache
