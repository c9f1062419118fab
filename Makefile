# `make demo` and `make test` each create the virtual environment and install what they need.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
EXTRAS ?= test

.PHONY: demo test bench clean

$(VENV)/.installed-$(EXTRAS): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[$(EXTRAS)]"
	touch $@

demo: $(VENV)/.installed-$(EXTRAS)
	$(BIN)/fleet-env demo

test: $(VENV)/.installed-$(EXTRAS)
	$(BIN)/python -m pytest

bench: $(VENV)/.installed-$(EXTRAS)
	$(BIN)/python benchmarks/physics_speed.py

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis
