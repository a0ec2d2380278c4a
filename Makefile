# The two commands a newcomer types: `make run` and `make test`. Both install what is missing.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
# The numba kernels are compiled ahead (see the README); again whenever a planner source changes,
# so that a time limit never pays for compiling an edited kernel. A warm cache makes it ~2 s.
WARM := $(VENV)/.warm-stamp
PLANNER_SOURCES := $(wildcard planner/*.py planner/*/*.py)
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: run test install browser axe bench bench-load clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

$(WARM): $(STAMP) $(PLANNER_SOURCES)
	$(PY) -m planner.warmup
	touch $(WARM)

install: $(STAMP) $(WARM)

# Debian's chromium drives the browser tests (Playwright cannot download its own browser here).
browser:
	@command -v chromium >/dev/null || { $(SUDO) apt-get update -qq && $(SUDO) apt-get install -y -qq chromium; }

# axe-core (npm registry, version pinned) audits every page in the browser tests for WCAG 2 A/AA.
AXE := $(VENV)/npm/node_modules/axe-core/axe.min.js
$(AXE):
	npm install --silent --no-save --no-package-lock --no-audit --no-fund --prefix $(VENV)/npm axe-core@4.10.3

axe: $(AXE)

run: $(STAMP) $(WARM)
	$(BIN)/explicable db upgrade
	$(BIN)/explicable study import --if-empty studies/car studies/delivery
	$(BIN)/explicable serve

# The database tests run on SQLite and, when the local server answers, on PostgreSQL too (each
# run creates and drops its own database); the summary says so when PostgreSQL was skipped.
test: $(STAMP) $(WARM) browser $(AXE)
	@$(PY) -c "import psycopg; psycopg.connect('host=127.0.0.1 port=5432 user=postgres dbname=test', connect_timeout=3).close()" 2>/dev/null \
		&& echo "PostgreSQL at 127.0.0.1:5432 answers: database tests run on SQLite and PostgreSQL" \
		|| echo "PostgreSQL at 127.0.0.1:5432 does NOT answer: database tests run on SQLite only"
	$(BIN)/pytest

bench: $(STAMP) $(WARM)
	$(PY) bench/planner.py
	$(PY) bench/search.py

# The Prolific launch over loopback (minutes; see the README, "Serving a launch").
bench-load: $(STAMP) $(WARM)
	$(PY) bench/load.py --db sqlite
	$(PY) bench/load.py --db postgresql

clean:
	rm -rf $(VENV) var tests/artifacts
