# photokit -- the two commands of the README, and a few helpers.
#   make demo   set up .venv, install, run the main job
#   make test   set up .venv, install, run ruff and every test (library, chapters, exercises)
PYTHON ?= python3
VENV   ?= .venv
PY      = $(VENV)/bin/python
STAMP   = $(VENV)/.photokit-installed
export MPLBACKEND = Agg

.PHONY: setup test demo lab lint bench clean release

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	@touch $(STAMP)

setup: $(STAMP)

lint: setup
	$(VENV)/bin/ruff check photokit tests benchmarks

test: setup lint
	$(PY) -m pytest

demo: setup
	$(VENV)/bin/photokit demo
	$(VENV)/bin/photokit cro-experiment --out results/cro --json results/cro/experiment.json

# JupyterLab on the chapters, with the MyST .md files opening as notebooks (jupytext).
lab: setup
	@mkdir -p $(VENV)/share/jupyter/lab/settings
	@printf '%s\n' '{"@jupyterlab/docmanager-extension:plugin": {"defaultViewers": {"markdown": "Jupytext Notebook", "myst": "Jupytext Notebook"}}}' \
		> $(VENV)/share/jupyter/lab/settings/overrides.json
	$(VENV)/bin/jupyter lab --notebook-dir=chapters $(if $(filter 0,$(shell id -u)),--allow-root,)

# the student release of every exercise set, into release/ (ignored by git)
release: setup
	@for d in exercises/ex*/; do $(VENV)/bin/photokit release $$d --out release/$$(basename $$d) || exit 1; done

bench: setup
	$(PY) -m pip install --quiet -e '.[dev,bench]'
	$(PY) benchmarks/foundation.py
	$(PY) benchmarks/bal.py
	$(PY) benchmarks/rig.py
	$(PY) benchmarks/grading.py

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache .hypothesis build *.egg-info release
