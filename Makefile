# Everything installs itself: `make demo` and `make test` work on a fresh Debian machine.
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
export MUJOCO_GL ?= osmesa
export PYOPENGL_PLATFORM ?= osmesa
STAMP := $(VENV)/.installed

.PHONY: setup demo test test-fast bench corner-states clean-data

$(STAMP): pyproject.toml
	@if ! ldconfig -p | grep -q libOSMesa; then \
	  echo "installing Debian libosmesa6 (headless MuJoCo rendering)"; \
	  (apt-get update -qq && apt-get install -y -qq libosmesa6) || \
	  { echo "error: could not install libosmesa6 (need root and Debian's package mirror)"; exit 1; }; \
	fi
	@test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip 2>/dev/null || true
	$(PY) -m pip install -q -e ".[dev]"
	@touch $(STAMP)

setup: $(STAMP)

# The main job on the embedded default: a small training-towel dataset and its contact sheet.
demo: $(STAMP)
	$(PY) -m clothsim.generate data=small workers=2 out=data/demo_train
	@echo "contact sheet: data/demo_train/contact_sheet.png"

test: $(STAMP)
	$(PY) -m pytest -q

test-fast: $(STAMP)
	$(PY) -m pytest -q -m "not slow"

bench: $(STAMP)
	$(PY) benchmarks/generation.py

corner-states: $(STAMP)
	$(PY) benchmarks/corner_states.py --cloths train a b c d --n 500 --workers 2

clean-data:
	rm -rf data/demo_train
