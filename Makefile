# `make demo` installs the environment with its render extra and runs the expert; `make test` installs everything and runs the tests.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: demo test test-rllib bench clean

$(VENV)/.created:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	touch $@

# the demo needs the environment and the render extra only (no torch)
$(VENV)/.demo: pyproject.toml $(VENV)/.created
	$(BIN)/python -m pip install --quiet -e ".[render]"
	touch $@

$(VENV)/.installed: pyproject.toml $(VENV)/.demo
	# the pinned torch first: it is the CPU wheel where one is provided locally (no multi-GB CUDA pull)
	$(BIN)/python -m pip install --quiet "torch==2.13.0"
	$(BIN)/python -m pip install --quiet -e ".[all]"
	touch $@

demo: $(VENV)/.demo
	SDL_VIDEODRIVER=$${SDL_VIDEODRIVER:-dummy} $(BIN)/fleet-env demo --out out/demo

test: $(VENV)/.installed
	$(BIN)/python -m ruff check fleet_env baselines training tests benchmarks
	SDL_VIDEODRIVER=dummy $(BIN)/python -m pytest -n 2

# A venv of its own with the pinned torch first, then the project with the extras $(2): $(call side_venv,DIR,EXTRAS)
define side_venv
	$(PYTHON) -m venv $(1)
	$(1)/bin/python -m pip install --quiet --upgrade pip
	$(1)/bin/python -m pip install --quiet "torch==2.13.0"
	$(1)/bin/python -m pip install --quiet -e ".[$(2)]"
	touch $@
endef

# RLlib pins its own gymnasium (1.2): its test runs in a venv of its own
RLLIB := .venv-rllib
RLLIB_EXTRAS := rllib,render,test
$(RLLIB)/.installed: pyproject.toml
	$(call side_venv,$(RLLIB),$(RLLIB_EXTRAS))

test-rllib: $(RLLIB)/.installed
	SDL_VIDEODRIVER=dummy $(RLLIB)/bin/python -m pytest -p no:cacheprovider tests/test_rllib.py

# the benchmarks run in their own venv: the peers (VMAS, MPE2) pull packages that clash with the render extra
BENCH := .venv-bench
BENCH_EXTRAS := train,bench
$(BENCH)/.installed: pyproject.toml
	$(call side_venv,$(BENCH),$(BENCH_EXTRAS))

bench: $(BENCH)/.installed
	$(BENCH)/bin/python benchmarks/physics_speed.py
	$(BENCH)/bin/python benchmarks/env_speed.py

clean:
	rm -rf $(VENV) $(BENCH) $(RLLIB) .pytest_cache .hypothesis out
