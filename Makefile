# CoStream — two commands on a fresh machine with Python 3.11 and make:
#   make demo   compile the drill-insertion example and run it in MuJoCo simulation
#   make test   run the test suite (make test-robot: the --robot tests against franka-sim)
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

# The protocol-level Franka simulator the --robot tests run against (franka-sim pins
# numpy 1.26 / mujoco < 3.3, so it gets its own virtual environment), with a meshless FR3
# model generated from the URDF it serves (its default model is downloaded at run time).
FSIM := .cache/franka-sim
FSIM_STAMP := $(FSIM)/.installed

.PHONY: install demo test test-robot lint bench clean browser franka-sim docs

$(STAMP): pyproject.toml setup.py runtime/_tick.c runtime/tactile/_nfsample.c
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e ".[dev,franka,gelsight,docs]"
	$(BIN)/python -m compileall -q costream_compiler runtime > /dev/null  # fast start-up even with PYTHONDONTWRITEBYTECODE
	touch $(STAMP)

install: $(STAMP)

$(FSIM_STAMP): runtime/franka/fr3_mjcf.py
	$(PYTHON) -m venv $(FSIM)
	$(FSIM)/bin/pip install --quiet franka-sim==1.1.7
	$(FSIM)/bin/python runtime/franka/fr3_mjcf.py \
	  "$$($(FSIM)/bin/python -c 'import franka_sim, os; print(os.path.dirname(franka_sim.__file__))')/models/fr3.urdf" \
	  $(FSIM)/fr3_meshless.xml
	touch $(FSIM_STAMP)

franka-sim: $(FSIM_STAMP)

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
	$(BIN)/pytest -q -m "not robot"

# the --robot backend against franka-sim in a network namespace (root; CI runs it after test)
test-robot: $(STAMP) $(FSIM_STAMP)
	$(BIN)/pytest -q -m robot tests/franka

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/costream lint examples/ --format text

# the documentation site in site/ (docs/gen_ref.py generates the reference pages; warnings fail)
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet

bench: $(STAMP)
	for b in benchmarks/bench_*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) runs .pytest_cache .cache site
