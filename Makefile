# Two commands for a newcomer: `make demo` (the main job) and `make test`.
# Both create the virtual environment .venv on first use.

PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
CLI := $(VENV)/bin/modal-gateway
OUT ?= out

.PHONY: all demo test accuracy bench clean

all: test

$(VENV)/.installed: pyproject.toml setup.py gateway/_build.py $(wildcard csrc/*.c csrc/*.h)
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $@

venv: $(VENV)/.installed

demo: $(VENV)/.installed
	@mkdir -p $(OUT)
	$(CLI) simulate rig-ramp --out $(OUT)/rig-ramp.csv
	$(CLI) track $(OUT)/rig-ramp.csv --fs 1000 --mode 10 --memory 4 \
		--out $(OUT)/results.csv --plot $(OUT)/plot.png --truth $(OUT)/rig-ramp.truth.csv

test: $(VENV)/.installed
	$(PY) -m pytest -q

accuracy: $(VENV)/.installed
	$(PY) scripts/accuracy.py

bench: $(VENV)/.installed
	$(CLI) bench

clean:
	rm -rf $(VENV) $(OUT) build *.egg-info gateway/*.so gateway/_mgw_kernel*.c
