# Build / test entry points.  Everything runs from the project venv (.venv).

SHELL := /bin/bash
PYTHON_BOOTSTRAP := $(shell command -v python3.11 >/dev/null 2>&1 && echo python3.11 || echo python3)
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
DIST := dist

# Blender's own extension CLI (what `blender --command extension ...` runs), from the bpy wheel.
BLENDER_EXT = $(shell $(PY) -c "import importlib.util, pathlib; print(pathlib.Path(importlib.util.find_spec('bpy').origin).parent / '5.0/scripts/addons_core/bl_pkg/cli/blender_ext.py')")

.PHONY: venv test test-gui demo zip validate mutation clean distclean

venv: $(STAMP)

$(STAMP): requirements-dev.txt scripts/fetch_wheels.sh
	$(PYTHON_BOOTSTRAP) -m venv $(VENV)
	$(PY) -m pip install -r requirements-dev.txt
	scripts/fetch_wheels.sh $(PY)
	touch $@

# one test file per worker, as many workers as cores (pytest-xdist)
test: $(STAMP)
	$(PY) -m pytest -q -n auto --dist loadfile

# The real-Blender GUI test: Blender 4.3 in a cached Debian chroot under Xvfb (needs root).
test-gui: $(STAMP)
	scripts/run_gui_test.sh results/gui

demo: $(STAMP)
	$(PY) scripts/plan_cameras.py --seed 3 --out results/demo/plan.json --save-blend results/demo/plan.blend --summary-png

validate: $(STAMP)
	$(PY) $(BLENDER_EXT) validate .

# Mutation testing of the numpy core (an hour or more on 2 cores; not run by CI). Scores:
# docs/mutation.md. Both groups of modules; one of them: make mutation GROUPS=stages; one module:
# MODULES=refine TESTS="core_problem test_refine_core" GROUP=stages scripts/mutation.sh DIR
GROUPS ?= base stages
mutation: $(STAMP)
	$(PY) -m pip install -q mutmut==3.8.1
	for g in $(GROUPS); do GROUP=$$g scripts/mutation.sh results/mutation-$$g || exit 1; done

zip: $(STAMP)
	mkdir -p $(DIST)
	$(PY) $(BLENDER_EXT) build --source-dir . --output-dir $(DIST) --split-platforms

clean:
	rm -rf $(DIST) results .pytest_cache
	find . \( -path ./$(VENV) -o -path ./.cache \) -prune -o -name __pycache__ -type d -exec rm -rf {} +

distclean: clean
	rm -rf $(VENV) wheels
