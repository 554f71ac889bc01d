# Each target builds its own virtual environment in .venv from pyproject.toml.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: test demo lint derivations clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test,plot,study]"
	touch $(STAMP)

## make test: lint, then the whole test suite (doctests included), as CI runs it
test: $(STAMP)
	$(PY) -m ruff check robustlmi tests examples
	$(PY) -m pytest

## make demo: the glucose reproduction (eight figures, summary.md/json in out/glucose), then
## the robust-vs-optimal learning demo on a 2-state plant (out/learning_demo.json)
demo: $(STAMP)
	$(PY) examples/glucose_reproduction.py --out out/glucose --jobs 2
	$(PY) examples/learning_demo.py --seeds 50 --json out/learning_demo.json

lint: $(STAMP)
	$(PY) -m ruff check robustlmi tests examples

clean:
	rm -rf $(VENV) out .pytest_cache
