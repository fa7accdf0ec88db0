# Set-up is part of every target: each creates and uses .venv itself.
VENV    := .venv
PYTHON  := $(VENV)/bin/python
STAMP   := $(VENV)/.installed-stamp
NODE_STAMP := node_modules/.installed-stamp
SYSPY   ?= python3

.PHONY: demo test test-fast lint bench clean browser

$(STAMP): pyproject.toml constraints.txt
	$(SYSPY) -m venv $(VENV)
	$(PYTHON) -m pip install --quiet -c constraints.txt -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/xvr demo

# Two workers for the two cores; each test file stays on one worker (--dist loadfile),
# so a file's module-scoped browser is one. Files go out in the order collected
# (--no-loadscope-reorder), which tests/conftest.py makes longest first, so that no long
# file is left for one core at the end (timings: benchmarks/README.md).
# Lint first (make lint): a lint error fails make test, and so CI, like a failing test.
test: lint browser $(NODE_STAMP)
	$(PYTHON) -m pytest -q -n 2 --dist loadfile --no-loadscope-reorder
	node --test tests/client/js/ tests/console/js/

# The fast tier: every test and doctest not marked slow, network or subprocess
# (markers in pyproject.toml): no server, no other program, nothing long. A new test is
# in it unless it carries one of those markers.
test-fast: $(STAMP)
	$(PYTHON) -m pytest -q -m "not slow and not network and not subprocess" tests study analysis

# Front-end packages pinned in package-lock.json: three.js and the font are
# vendored under study/client/static/vendor/ (a test checks them against these);
# iwer, the emulated Quest 3 of the client's browser tests, and eslint (make lint)
# are development-only.
$(NODE_STAMP): package.json package-lock.json
	npm ci --no-audit --no-fund --loglevel=error
	touch $(NODE_STAMP)

# The console's end-to-end tests drive Debian's headless Chromium through
# Playwright (never `playwright install`: no browser downloads here).
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  echo "installing Debian's chromium for the console's browser tests"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium fonts-dejavu-core >/dev/null; }

# ruff and mypy for Python, eslint (pinned in package-lock.json, eslint.config.mjs) for
# the pages' JavaScript, the JavaScript tests and the client benchmark.
lint: $(STAMP) $(NODE_STAMP)
	$(VENV)/bin/ruff check study analysis tests benchmarks docs
	$(VENV)/bin/ruff format --check study analysis tests benchmarks
	$(VENV)/bin/mypy
	node_modules/.bin/eslint .

# Benchmark files are bench_*.py so that make test never collects them.
bench: $(STAMP)
	$(PYTHON) -m pytest -q benchmarks -o python_files='bench_*.py' --benchmark-enable --benchmark-only

clean:
	rm -rf $(VENV) node_modules reports/demo .pytest_cache .mypy_cache .ruff_cache
