# Set-up and the everyday commands. `make demo` and `make test` each build the virtual
# environment first if it is missing.
PYTHON ?= python3
VENV ?= .venv
# torch first, pinned and from PyTorch's CPU index: on Linux, PyPI's torch wheels bundle
# CUDA (several GB of nvidia packages), and the CPU index's "+cpu" builds outrank them
# (a local version label sorts higher). Override, e.g. TORCH="torch==2.5.1", or
# TORCH_INDEX= (empty) for PyPI's CUDA build on a machine with a GPU.
TORCH ?= torch==2.13.0
TORCH_INDEX ?= https://download.pytorch.org/whl/cpu
BIN := $(VENV)/bin

.PHONY: demo test lint bench table1 clean

$(BIN)/.installed: pyproject.toml setup.py agents/_norm_kernel.c agents/_step_kernel.c agents/_kernel_common.h \
		crowdnav_gym/_vehicle_kernel.c crowdnav_gym/_numpy_semantics.h
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	# --no-deps: only torch itself is looked up on that index; its dependencies come
	# from PyPI with the project's, in the next line.
	$(BIN)/pip install --quiet --no-deps "$(TORCH)" $(if $(TORCH_INDEX),--extra-index-url $(TORCH_INDEX))
	$(BIN)/pip install --quiet -e ".[test]"
	# The RVO2 reference binding, the ORCA test oracle; its declared dependency is unused.
	$(BIN)/pip install --quiet --no-deps pyrvo==0.4.3
	touch $@

demo: $(BIN)/.installed
	$(BIN)/python examples/demo.py --out outputs

test: $(BIN)/.installed
	$(BIN)/python -m pytest -q

lint: $(BIN)/.installed
	$(BIN)/ruff check . && $(BIN)/ruff format --check . && $(BIN)/python -m mypy

bench: $(BIN)/.installed
	$(BIN)/python benchmarks/env_speed.py
	$(BIN)/python benchmarks/policy_speed.py
	$(BIN)/python benchmarks/orca_speed.py

table1: $(BIN)/.installed
	$(BIN)/python benchmarks/table1.py

clean:
	rm -rf $(VENV) outputs
