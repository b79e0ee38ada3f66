# Two commands do all the set-up on a fresh Debian machine with Python 3.11 and make:
#   make demo   - create .venv, install metro, run `metro demo` on the simulated cell
#   make test   - the same set-up, then ruff (lint and format check), then the whole test suite
#   make test-fast - the tests not marked slow (1605 tests in 39 s on 2 cores, 40 s with ruff;
#                    the full suite, 1866 tests in 7 min 30 s, stays in `make test`)
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
BASE   := $(VENV)/.installed-base
FULL   := $(VENV)/.installed-test

# Debian packages the tests need: libusb for open3d (the 3-D CAD checks), chromium for the
# report's browser tests, EGL and Mesa's software OpenGL for the one test that renders through
# the physics cell's MuJoCo camera (metro itself imports MuJoCo with OpenGL off). Installed when
# missing (as root).
DEBS := libusb-1.0-0 chromium fonts-dejavu-core libegl1 libegl-mesa0 libgl1-mesa-dri

.PHONY: demo test test-fast bench lint clean system-deps

# The demo needs metro's own dependencies and MuJoCo (its closed loop, the physics cell: no
# OpenGL needed); the tests add pytest and friends and open3d.
$(BASE): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[sim]'
	touch $(BASE)

$(FULL): $(BASE)
	$(BIN)/pip install --quiet -e '.[dev,3d,sim]'
	touch $(FULL)

demo: $(BASE)
	$(BIN)/metro demo --force

system-deps:
	@missing=""; for p in $(DEBS); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; \
	  else echo "missing Debian packages:$$missing (run as root, or: sudo apt-get install$$missing)"; fi; \
	fi

test: $(FULL) system-deps lint
	$(BIN)/python -m pytest metro tests

test-fast: $(FULL) system-deps lint
	$(BIN)/python -m pytest -m "not slow" metro tests

bench: $(FULL)
	$(BIN)/python -m bench

# ruff over the whole tree: lint rules and the formatting (CI runs make test, so both hold).
lint: $(FULL)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

clean:
	rm -rf $(VENV) metro-demo
