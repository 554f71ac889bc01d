# Each target builds its own virtual environment in .venv from pyproject.toml, with every
# package at the exact version of requirements.lock (refresh it with `make lock`).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
LOCK := requirements.lock
# the extras `make test` and CI install (the simglucose bridge and the dask backend included;
# `ray` is left out: a large install, tested where it is installed)
EXTRAS := test,plot,study,docs,simglucose,cluster
PIP := -m pip install --quiet --disable-pip-version-check
# bash, so that the demo can time its steps
SHELL := /bin/bash

.PHONY: test test-mutation test-latest demo study docs docs-results bench lint lock clean

# the demo's environment: the library with its figure and study extras
$(VENV)/.demo: pyproject.toml $(LOCK)
	$(PYTHON) -m venv $(VENV)
	$(PY) $(PIP) -c $(LOCK) -e ".[plot,study]"
	touch $@

# everything: tests, docs, the simglucose bridge
$(VENV)/.full: $(VENV)/.demo
	$(PY) $(PIP) -c $(LOCK) -e ".[$(EXTRAS)]"
	touch $@

## make test: lint, then the whole test suite (doctests included), as CI runs it
test: $(VENV)/.full
	$(PY) -m ruff check robustlmi tests examples benchmarks docs tools
	$(PY) -m pytest

## make test-mutation: the mutation suite (tools/mutate.py): each unsound edit of its list is
## applied to a temporary copy of the library and must make the fast tests fail; prints the
## table mutation -> killing test (not in CI: about 10-20 min)
test-mutation: $(VENV)/.full
	$(PY) -m ruff check tools
	$(PY) tools/mutate.py

## make test-latest: the same suite in .venv-latest, installed WITHOUT the lock (the newest
## versions the registry serves today), so that drift shows up; prints what it resolved
test-latest:
	rm -rf .venv-latest
	$(PYTHON) -m venv .venv-latest
	.venv-latest/bin/python $(PIP) --upgrade -e ".[$(EXTRAS)]"
	mkdir -p out
	.venv-latest/bin/python -m pip freeze --exclude-editable --disable-pip-version-check \
		> out/latest-versions.txt
	@echo "resolved versions written to out/latest-versions.txt"
	.venv-latest/bin/python -m ruff check robustlmi tests examples benchmarks docs tools
	.venv-latest/bin/python -m pytest -p no:cacheprovider

## make lock: rebuild requirements.lock from a fresh environment with every extra
lock:
	rm -rf .venv-lock
	$(PYTHON) -m venv .venv-lock
	.venv-lock/bin/python $(PIP) -e ".[$(EXTRAS)]"
	{ echo "# Exact versions that make test, make demo and CI install (pip install -c)."; \
	  echo "# Written by 'make lock' from a fresh venv with the extras make test installs ($(EXTRAS)):"; \
	  echo "# $$(.venv-lock/bin/python --version), $$(date -u +%Y-%m-%d). Do not edit by hand."; \
	  .venv-lock/bin/python -m pip freeze --exclude-editable --disable-pip-version-check; \
	} > $(LOCK)
	rm -rf .venv-lock
	@echo "$(LOCK) refreshed; run 'make clean test' to check it"

## make demo: the glucose reproduction (eight figures, summary.md/json in out/glucose), then
## the robust-vs-optimal learning demo on a 2-state plant (out/learning_demo.json)
demo: $(VENV)/.demo
	@start=$$(date +%s); \
	$(PY) examples/glucose_reproduction.py --out out/glucose --jobs 2 && \
	echo "make demo: glucose reproduction took $$(( $$(date +%s) - start )) s"
	@start=$$(date +%s); \
	$(PY) examples/learning_demo.py --seeds 50 --jobs 2 --json out/learning_demo.json && \
	echo "make demo: learning demo took $$(( $$(date +%s) - start )) s"

## make study: the longer studies (glucose learning with certified updates; 1000-run safety)
study: $(VENV)/.demo
	$(PY) examples/glucose_learning_study.py --out out/glucose_learning --jobs 2
	$(PY) -m robustlmi.apps.safety_study --runs 1000 --jobs 2 --out out/study --plot

## make docs: HTML in docs/_build/html (warnings are errors, tutorials executed), then doctests
docs: $(VENV)/.full
	$(PY) -m sphinx -W --keep-going -b html docs docs/_build/html
	$(PY) -m sphinx -W --keep-going -b doctest docs docs/_build/doctest

## make docs-results: rerun the studies and rewrite the measured tables that the docs include
## (docs/results/*.md; each fragment names the command that wrote it). Slow: about 10-40 min,
## plus the simglucose cohort study (its fragments' first line gives its wall time)
docs-results: $(VENV)/.full
	$(PY) examples/glucose_reproduction.py --out out/glucose --jobs 2 --docs docs/results
	$(PY) examples/glucose_learning_study.py --out out/glucose_learning --jobs 2 \
		--docs docs/results
	$(PY) examples/simglucose_study.py --jobs 2 --out out/simglucose --docs docs/results
	$(PY) examples/simglucose_cohorts.py --jobs 2 --out out/simglucose_cohorts --docs docs/results
	$(PY) -m robustlmi.apps.glucose_claims --seeds 50 --jobs 2 --docs docs/results --json out/glucose_claims.json

## make bench: speed benchmarks (never part of the tests); prints ratios, writes out/bench.json
## and docs/results/performance.md (the tables docs/performance.md includes), then entrywise
## mode against general and vertex mode (docs/results/entrywise.md). About 4 + 10 min
bench: $(VENV)/.demo
	$(PY) benchmarks/bench.py --json out/bench.json --docs docs/results
	$(PY) benchmarks/entrywise.py --json out/bench_entrywise.json --docs docs/results

lint: $(VENV)/.full
	$(PY) -m ruff check robustlmi tests examples benchmarks docs tools

clean:
	rm -rf $(VENV) .venv-latest .venv-lock out .pytest_cache \
		docs/_build docs/_generated docs/api docs/auto_tutorials docs/sg_execution_times.rst
