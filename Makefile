# Two commands do all set-up: `make demo` and `make test`. Both create .venv and install mazebot into it.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# Core modules that mypy checks (the pure core: no LCM, no web, no plotting).
MYPY_CORE := src/mazebot/geometry.py src/mazebot/grid.py src/mazebot/errors.py src/mazebot/robot.py \
	src/mazebot/metrics.py src/mazebot/clock.py src/mazebot/io src/mazebot/sim \
	src/mazebot/odometry src/mazebot/control src/mazebot/slam src/mazebot/planning src/mazebot/exploration

.PHONY: install test lint demo clean browser

install: $(STAMP)

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[dev,ray]'
	touch $(STAMP)

# Debian's Chromium for the viewer's browser test (no browser download); skipped where apt is unavailable.
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
	      || echo "chromium could not be installed; the browser test will skip"; \
	  else echo "no apt-get as root; the browser test will skip"; fi; }

lint: install
	$(BIN)/ruff check src tests
	$(BIN)/mypy $(MYPY_CORE)

test: install browser lint
	$(BIN)/pytest -q

demo: install
	$(BIN)/mazebot explore --maze 1 --out runs/demo

clean:
	rm -rf $(VENV) runs .pytest_cache .mypy_cache .ruff_cache
