# Every target builds .venv itself: torch 2.13.0's CPU build goes in first, so
# nothing that depends on torch can pull a multi-GB CUDA build. PyPI's Linux wheel of
# torch==2.13.0 is the CUDA one, so on Linux the CPU build is asked for by name,
# 2.13.0+cpu: a machine's own wheels (its pip configuration), else PyTorch's CPU index,
# and never PyPI's CUDA wheel. macOS wheels are CPU builds without that suffix.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
TORCH := torch==2.13.0$(if $(filter Darwin,$(shell uname -s)),,+cpu)
TORCH_CPU_INDEX ?= https://download.pytorch.org/whl/cpu

.PHONY: venv demo test bench docs clean

# version.py too: the installed metadata (pip show, importlib.metadata) holds the version.
$(STAMP): setup.cfg pyproject.toml Makefile sb3_flocking/version.py
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet '$(TORCH)' 2>/dev/null \
	  || { echo "make: $(TORCH) is not among this machine's wheels: from $(TORCH_CPU_INDEX)" >&2; \
	       $(BIN)/pip install --quiet '$(TORCH)' --index-url $(TORCH_CPU_INDEX); }
	$(BIN)/pip install --quiet -e '.[dev,results,docs,sweep,zoo]'
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/sb3-flocking demo

# The tests (blocks of one docs page stay on one worker: tests/test_docs.py), then the docs.
test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 --dist loadgroup
	$(MAKE) docs

# The documentation site, every warning an error (-E: a fresh environment, so a warning
# is never hidden by an earlier build); output in docs/_build/html.
docs: $(STAMP)
	$(BIN)/sphinx-build -E -W --keep-going -b html docs docs/_build/html

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_env.py

clean:
	rm -rf $(VENV) build *.egg-info docs/_build
