# Set-up is part of every target: each creates and uses .venv itself.
VENV    := .venv
PYTHON  := $(VENV)/bin/python
STAMP   := $(VENV)/.installed-stamp
NODE_STAMP := node_modules/.installed-stamp
SYSPY   ?= python3

.PHONY: demo test lint bench clean browser

$(STAMP): pyproject.toml constraints.txt
	$(SYSPY) -m venv $(VENV)
	$(PYTHON) -m pip install --quiet -c constraints.txt -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/xvr demo

test: $(STAMP) browser $(NODE_STAMP)
	$(PYTHON) -m pytest -q
	node --test tests/client/js/

# Front-end packages pinned in package-lock.json: three.js and the font are
# vendored under study/client/static/vendor/ (a test checks them against these);
# iwer, the emulated Quest 3 of the client's browser tests, is test-only.
$(NODE_STAMP): package.json package-lock.json
	npm ci --no-audit --no-fund --loglevel=error
	touch $(NODE_STAMP)

# The console's end-to-end tests drive Debian's headless Chromium through
# Playwright (never `playwright install`: no browser downloads here).
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  echo "installing Debian's chromium for the console's browser tests"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium fonts-dejavu-core >/dev/null; }

lint: $(STAMP)
	$(VENV)/bin/ruff check study analysis tests benchmarks
	$(VENV)/bin/mypy

# Benchmark files are bench_*.py so that make test never collects them.
bench: $(STAMP)
	$(PYTHON) -m pytest -q benchmarks -o python_files='bench_*.py' --benchmark-enable --benchmark-only

clean:
	rm -rf $(VENV) node_modules data/reports/demo .pytest_cache .mypy_cache .ruff_cache
