# Each target builds its own virtual environment in .venv from pyproject.toml.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: test demo study docs bench lint clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test,plot,study,docs]"
	touch $(STAMP)

## make test: lint, then the whole test suite (doctests included), as CI runs it
test: $(STAMP)
	$(PY) -m ruff check robustlmi tests examples benchmarks docs
	$(PY) -m pytest

## make demo: the glucose reproduction (eight figures, summary.md/json in out/glucose), then
## the robust-vs-optimal learning demo on a 2-state plant (out/learning_demo.json)
demo: $(STAMP)
	$(PY) examples/glucose_reproduction.py --out out/glucose --jobs 2
	$(PY) examples/learning_demo.py --seeds 50 --json out/learning_demo.json

## make study: the longer studies (glucose learning with certified updates; 1000-run safety)
study: $(STAMP)
	$(PY) examples/glucose_learning_study.py --out out/glucose_learning --jobs 2
	$(PY) -m robustlmi.study --runs 1000 --jobs 2 --out out/study

## make docs: HTML in docs/_build/html (warnings are errors, tutorials executed), then doctests
docs: $(STAMP)
	$(PY) -m sphinx -W --keep-going -b html docs docs/_build/html
	$(PY) -m sphinx -W --keep-going -b doctest docs docs/_build/doctest

## make bench: speed benchmarks (never part of the tests); prints ratios, writes out/bench.json
bench: $(STAMP)
	$(PY) benchmarks/bench.py --json out/bench.json

lint: $(STAMP)
	$(PY) -m ruff check robustlmi tests examples benchmarks docs

clean:
	rm -rf $(VENV) out .pytest_cache docs/_build docs/_generated docs/api docs/auto_tutorials \
		docs/sg_execution_times.rst
