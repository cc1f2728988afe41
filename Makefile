# robomemory — `make run` starts the service with sample memories; `make test` runs every test.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
PORT   ?= 8000
HOST   ?= 127.0.0.1
APT_PACKAGES := chromium default-jre-headless wrk
STAMP  := $(VENV)/.installed
PLOTLY_DIR := service/plotly_bundle
PLOTLY := $(PLOTLY_DIR)/dist/manifest.json

#: the extras `make install` installs (dev: tests and lint; rerun: the Rerun export)
EXTRAS ?= dev,rerun

.PHONY: install run test lint bench clean system-deps constraints

install: system-deps $(STAMP) $(PLOTLY)

# Debian packages the project needs: Chromium (browser tests),
# a Java runtime (the HermiT reasoner), wrk (bench/http_routes.py's load generator), and Node.js
# with npm where there is none (they build the pages' Plotly bundle). Installed only when missing.
system-deps:
	@missing=""; for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	command -v npm >/dev/null 2>&1 || missing="$$missing nodejs npm"; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -c constraints.txt -e '.[$(EXTRAS)]'
	touch $(STAMP)

# constraints.txt compiled by uv (a dev dependency) from pyproject.toml's ranges, every extra
# included, the pins already in it kept where the ranges allow (`UPGRADE=--upgrade` lifts them)
constraints:
	$(BIN)/uv pip compile pyproject.toml --all-extras --python-version 3.11 --quiet $(UPGRADE) \
	  --custom-compile-command "make constraints" -o constraints.txt

# Plotly modules with the trace types the pages draw (see $(PLOTLY_DIR)/build.js), from the pinned npm lock
$(PLOTLY): $(PLOTLY_DIR)/package.json $(PLOTLY_DIR)/package-lock.json $(PLOTLY_DIR)/traces.json $(PLOTLY_DIR)/build.js
	cd $(PLOTLY_DIR) && npm ci --ignore-scripts --no-audit --no-fund --loglevel=error && node build.js

run: install
	ROBOMEMORY_DATA=$${ROBOMEMORY_DATA:-./var} $(BIN)/robomemory serve --samples --host $(HOST) --port $(PORT)

test: install
	$(BIN)/python -m pytest -q -n auto --dist loadfile

lint: install
	$(BIN)/ruff check . && $(BIN)/ruff format --check . && $(BIN)/lint-imports && $(BIN)/mypy

bench: install
	for b in bench/*.py; do $(BIN)/python $$b --quick || exit 1; done

clean:
	rm -rf $(VENV) var .pytest_cache tests/artifacts $(PLOTLY_DIR)/node_modules $(PLOTLY_DIR)/dist
