# maplite: set-up and main jobs. `make train` and `make test` work on a fresh machine.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.maplite-installed
# the pinned torch pair installs from the local wheel cache on this project's machines
TORCH_PINS ?= torch==2.14.1 torchvision==0.29.1

.PHONY: install data train test bench clean-data

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet $(TORCH_PINS)
	$(PY) -m pip install --quiet -e ".[train,dev]"
	touch $(STAMP)

install: $(STAMP)

# the embedded default: synthetic GROUNDED dataset, generated and packed (both skipped when complete)
data: $(STAMP)
	$(PY) simulate.py world=lgpr
	$(PY) train.py data_only=true

train: data
	$(PY) train.py model=lgprnet

# tests on the default dataset need it generated and packed first
test: data
	$(PY) -m pytest -q

bench: $(STAMP)
	for b in experiments/bench_*.py; do $(PY) $$b || exit 1; done

clean-data:
	rm -rf data/grounded_synth data/cache
