# Set-up is part of every target: each creates and uses .venv itself.
VENV    := .venv
PYTHON  := $(VENV)/bin/python
STAMP   := $(VENV)/.installed-stamp
SYSPY   ?= python3

.PHONY: demo test lint bench clean

$(STAMP): pyproject.toml constraints.txt
	$(SYSPY) -m venv $(VENV)
	$(PYTHON) -m pip install --quiet --upgrade pip
	$(PYTHON) -m pip install --quiet -c constraints.txt -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/xvr demo

test: $(STAMP)
	$(PYTHON) -m pytest -q

lint: $(STAMP)
	$(VENV)/bin/ruff check study analysis tests benchmarks
	$(VENV)/bin/mypy

bench: $(STAMP)
	$(PYTHON) -m pytest -q benchmarks --benchmark-enable --benchmark-only

clean:
	rm -rf $(VENV) reports/demo .pytest_cache .mypy_cache .ruff_cache
