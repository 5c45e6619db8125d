# shimmy: every target sets up the virtual environment it needs on a fresh machine.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
CONFIGS := paper-undamped paper-damped

.PHONY: setup test study figures docs example-measurements benchmark lint clean

$(BIN)/shimmy: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[test]'
	touch $@

# The numba kernels compiled once into numba's cache (else every worker process of the first
# run compiles them, about 17 s each); again after an edit of the kernels.
$(VENV)/.kernels: $(BIN)/shimmy shimmy_cli/model/contact_kernels.py shimmy_cli/numerics/characteristic_kernels.py
	$(BIN)/python -m shimmy_cli.model.warmup
	touch $@

# The package's bytecode written beforehand too: with PYTHONDONTWRITEBYTECODE set (as on some
# machines), every run and its fork server would compile its modules from source.
setup: $(BIN)/shimmy $(VENV)/.kernels
	$(BIN)/python -m compileall -q shimmy_cli

# Lint and format check first (fast), then the suite.
test: setup
	$(BIN)/ruff check shimmy_cli tests benchmarks
	$(BIN)/ruff format --check shimmy_cli tests benchmarks
	$(BIN)/pytest -q

SHIMMY := $(BIN)/shimmy
# Caster lengths below the low-speed lobes (l > 0.22 m), whose small cycles stay under the
# protocol's shimmy threshold.
EXAMPLE_LENGTHS := --caster-length 0.12 --caster-length 0.15 --caster-length 0.18 --caster-length 0.21
# paper-undamped: lengths whose first lobe starts above 0.3 m/s; its cycles are small (2 mrad threshold)
EXAMPLE_UNDAMPED := --caster-length 0.18 --caster-length 0.2 --caster-length 0.21

# The default study (pipelines/default.toml): charts, Hopf, limit cycles and their stability,
# nonlinear charts, bistability demo, treadmill, comparison with the example measurements.
study: setup
	$(SHIMMY) run pipelines/default.toml

# Every figure of the study for both configs (pipelines/figures.toml), copied into docs/.
# Cached: a second run recomputes nothing.
figures: setup
	$(SHIMMY) run pipelines/figures.toml
	for c in $(CONFIGS); do \
	  for f in chart hopf hopf_curves surface sections sections_labelled section_chart comparison; do \
	    cp data/results/$$c/$$f.png docs/$$f-$$c.png || exit 1; done; done
	cp data/results/paper-damped/curves.png docs/curves-paper-damped.png
	cp data/results/paper-damped/nonlinear_chart.png docs/nonlinear_chart-paper-damped.png
	cp data/results/paper-damped/bistable_small_kick.png docs/bistable-small-kick.png
	cp data/results/paper-damped/bistable_large_kick.png docs/bistable-large-kick.png
	cp data/results/paper-damped/treadmill.png docs/treadmill-paper-damped.png
	cp data/results/paper-damped/fit.png docs/fit-paper-damped.png
	for c in $(CONFIGS); do cp data/results/$$c/design-b_t/design.png docs/design-$$c.png || exit 1; done

docs: figures

# The simulated example measurement sets in data/measurements/ (shimmy treadmill + noise).
example-measurements: setup
	$(SHIMMY) treadmill --config configs/paper-damped.toml $(EXAMPLE_LENGTHS) --v-start 0.35 --v-stop 1.2 \
	  --v-step 0.01 --runs 3 --noise 0.01 --export data/measurements/example-simulated.csv \
	  --export-amplitudes data/measurements/example-simulated-amplitudes.csv --out data/results/examples
	$(SHIMMY) treadmill --config configs/paper-undamped.toml $(EXAMPLE_UNDAMPED) --v-start 0.3 --v-stop 1.2 \
	  --v-step 0.01 --threshold 0.002 --runs 2 --noise 0.01 \
	  --export data/measurements/example-simulated-undamped.csv --out data/results/examples-undamped

benchmark: setup
	$(BIN)/python benchmarks/bench_chart.py
	$(BIN)/python benchmarks/bench_chart_methods.py
	$(BIN)/python benchmarks/bench_simulate.py
	$(BIN)/python benchmarks/bench_continuation.py
	$(BIN)/python benchmarks/bench_nonlinear_chart.py
	$(BIN)/python benchmarks/bench_curve_chart.py
	$(BIN)/python benchmarks/bench_planes.py
	$(BIN)/python benchmarks/bench_multiplier_order.py
	$(BIN)/python benchmarks/bench_string_tyre.py
	$(BIN)/python benchmarks/bench_tread_vs_brush.py
	$(BIN)/python benchmarks/bench_tread_sigma_limit.py
	$(BIN)/python benchmarks/bench_commands.py
	$(BIN)/python benchmarks/bench_fit_profile.py
	$(BIN)/python benchmarks/bench_fit.py
	$(BIN)/python benchmarks/report.py

lint: setup
	$(BIN)/ruff check shimmy_cli tests benchmarks

clean:
	rm -rf data/results data/cache
