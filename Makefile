# `make demo` installs the environment with its render extra and runs the expert; `make test` installs everything and runs the tests.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: demo test test-slow test-rllib test-benchmarl bench clean

# pip byte-compiles what it installs one file at a time; compileall -j 0 writes the same .pyc files on every
# core (4-5 s less for the demo's install here); a file that does not compile is left as pip would leave it
PIP_INSTALL = $(1)/bin/python -m pip install --quiet --no-compile
BYTE_COMPILE = $(1)/bin/python -m compileall -q -j 0 $(1)/lib > /dev/null || true

$(VENV)/.created:
	@echo "make: a virtual environment in $(VENV)/ (Python's venv, with an upgraded pip)"
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	touch $@

# the demo needs the environment and the render extra only (no torch)
$(VENV)/.demo: pyproject.toml $(VENV)/.created
	@echo "make: installing fleet-env with its render extra into $(VENV)/ (numpy, scipy, gymnasium, pettingzoo, pymunk, pygame, pillow: ~300 MB)"
	$(call PIP_INSTALL,$(VENV)) -e ".[render]"
	$(call BYTE_COMPILE,$(VENV))
	touch $@

$(VENV)/.installed: pyproject.toml $(VENV)/.demo
	@echo "make: installing torch 2.13.0 (CPU) and every extra but rllib/bench into $(VENV)/ (SB3, TorchRL, Minari, pytest, ...: ~1.1 GB more)"
	# the pinned torch first: it is the CPU wheel where one is provided locally (no multi-GB CUDA pull)
	$(call PIP_INSTALL,$(VENV)) "torch==2.13.0"
	$(call PIP_INSTALL,$(VENV)) -e ".[all]"
	$(call BYTE_COMPILE,$(VENV))
	touch $@

demo: $(VENV)/.demo
	SDL_VIDEODRIVER=$${SDL_VIDEODRIVER:-dummy} $(BIN)/fleet-env demo --out out/demo

# the quick suite (ruff, then every test not marked slow); `make test-slow` runs the slow ones (.ci/run runs both)
test: $(VENV)/.installed
	$(BIN)/python -m ruff check fleet_env baselines training tests benchmarks
	SDL_VIDEODRIVER=dummy $(BIN)/python -m pytest -n 2 -m "not slow"

test-slow: $(VENV)/.installed
	SDL_VIDEODRIVER=dummy $(BIN)/python -m pytest -n 2 -m slow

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
	@echo "make: a venv in $(RLLIB)/ with torch 2.13.0 (CPU), Ray RLlib and its gymnasium 1.2, and fleet-env (~1.6 GB)"
	$(call side_venv,$(RLLIB),$(RLLIB_EXTRAS))

test-rllib: $(RLLIB)/.installed
	SDL_VIDEODRIVER=dummy $(RLLIB)/bin/python -m pytest -p no:cacheprovider tests/test_rllib.py

# BenchMARL 1.5 pins torchrl<0.12 (the main venv has 0.15) and asks for torchvision, which would pull a multi-GB CUDA
# torch over the pinned CPU one: a venv of its own, BenchMARL installed without torchvision (it never imports it)
BENCHMARL := .venv-benchmarl
$(BENCHMARL)/.installed: pyproject.toml
	@echo "make: a venv in $(BENCHMARL)/ with torch 2.13.0 (CPU), BenchMARL 1.5.2 and TorchRL 0.11, and fleet-env (~1.3 GB)"
	$(PYTHON) -m venv $(BENCHMARL)
	$(BENCHMARL)/bin/python -m pip install --quiet --upgrade pip
	$(BENCHMARL)/bin/python -m pip install --quiet "torch==2.13.0"
	$(BENCHMARL)/bin/python -m pip install --quiet --no-deps "benchmarl==1.5.2"
	$(BENCHMARL)/bin/python -m pip install --quiet "torchrl>=0.10,<0.12" tqdm hydra-core "av<14" -e ".[test]"
	touch $@

test-benchmarl: $(BENCHMARL)/.installed
	SDL_VIDEODRIVER=dummy $(BENCHMARL)/bin/python -m pytest -p no:cacheprovider tests/test_benchmarl.py

# the benchmarks run in their own venv: the peers (VMAS, MPE2) pull packages that clash with the render extra
BENCH := .venv-bench
BENCH_EXTRAS := train,bench
$(BENCH)/.installed: pyproject.toml
	@echo "make: a venv in $(BENCH)/ with torch 2.13.0 (CPU), SB3, VMAS and MPE2 (the speed peers), and fleet-env (~1.5 GB)"
	$(call side_venv,$(BENCH),$(BENCH_EXTRAS))

bench: $(BENCH)/.installed
	$(BENCH)/bin/python benchmarks/physics_speed.py
	$(BENCH)/bin/python benchmarks/env_speed.py

clean:
	rm -rf $(VENV) $(BENCH) $(RLLIB) $(BENCHMARL) .pytest_cache .hypothesis out
