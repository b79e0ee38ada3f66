# Two commands do all the set-up on a fresh Debian machine with Python 3.11 and make:
#   make demo   - create .venv, install metro, run `metro demo` on the simulated cell
#   make test   - the same set-up, then the whole test suite
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test bench lint clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/metro demo --force

test: $(STAMP)
	$(BIN)/python -m pytest metro tests

bench: $(STAMP)
	$(BIN)/python -m bench

lint: $(STAMP)
	$(BIN)/ruff check metro tests bench

clean:
	rm -rf $(VENV) metro-demo
