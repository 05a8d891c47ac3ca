# CoStream — two commands on a fresh machine with Python 3.11 and make:
#   make demo   compile the drill-insertion example and run it in MuJoCo simulation
#   make test   run the test suite
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo test lint bench clean browser

$(STAMP): pyproject.toml setup.py runtime/_tick.c
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e ".[dev]"
	$(BIN)/python -m compileall -q costream_compiler runtime > /dev/null  # fast start-up even with PYTHONDONTWRITEBYTECODE
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	mkdir -p runs
	$(BIN)/costream compile examples/drill_insertion/task.yaml -o runs/drill_insertion.plan.json
	$(BIN)/costream explain runs/drill_insertion.plan.json
	MUJOCO_GL=egl $(BIN)/costream run runs/drill_insertion.plan.json --sim --out runs/drill_insertion --video
	MUJOCO_GL=egl $(BIN)/costream report runs/drill_insertion
	$(BIN)/costream report runs/drill_insertion --html

# headless Chromium for the HTML report tests (the Debian package; quick when installed)
browser:
	bash .ci/ensure-chromium

test: $(STAMP) browser
	$(BIN)/pytest -q

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/costream lint examples/ --format text

bench: $(STAMP)
	for b in benchmarks/bench_*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) runs .pytest_cache
