# Two commands on a fresh clone: `make demo` and `make test`. Each sets up .venv by itself.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.robostriker-installed
DEMO_OUT ?= out/demo
SRC := mocap retarget skills strategy cli data tests benchmarks tools

.PHONY: venv demo test test-all check typecheck fmt bench constraints clean mjlab-env

venv: $(STAMP)

# torch goes in first and alone: the CPU build lies on the machine's disk (pip's find-links), and
# installing it before anything that depends on torch stops pip from pulling a multi-GB CUDA build.
$(STAMP): pyproject.toml constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -c constraints.txt -e ".[dev]"
	touch $(STAMP)

demo: $(STAMP)
	bash tools/demo.sh $(DEMO_OUT)

test: $(STAMP)
	$(PY) -m pytest -q -n 2 -p no:cacheprovider

test-all: $(STAMP)
	$(PY) -m pytest -q -n 2 -p no:cacheprovider -m ""

check: $(STAMP) typecheck
	$(VENV)/bin/ruff check $(SRC)
	$(VENV)/bin/ruff format --check $(SRC)

# mypy cannot follow the editable install's package-dir mapping, so it reads the package through a
# farm of symlinks that lays the folders out as `robostriker/<folder>`.
typecheck: $(STAMP)
	mkdir -p build/typecheck/robostriker
	for d in mocap retarget skills strategy cli data; do ln -sfn ../../../$$d build/typecheck/robostriker/$$d; done
	cd build/typecheck && ../../$(VENV)/bin/mypy -p robostriker --config-file ../../pyproject.toml

fmt: $(STAMP)
	$(VENV)/bin/ruff check --fix $(SRC)
	$(VENV)/bin/ruff format $(SRC)

bench: $(STAMP)
	$(PY) benchmarks/bench_mocap.py

constraints: $(STAMP)
	{ head -2 constraints.txt; $(PY) -m pip freeze --exclude-editable | grep -v -i "^robostriker" | sort -f; } > constraints.txt.new && mv constraints.txt.new constraints.txt

# mjlab (GPU training, `train tracker --backend mjlab`) pins its own mujoco, mujoco-warp and rsl-rl-lib,
# so it gets an environment of its own; robostriker drives it as a subprocess and needs nothing of
# itself installed there. torch goes in first (MJLAB_TORCH, from MJLAB_TORCH_INDEX when given: a CUDA
# wheel index that suits the machine's driver) and is then pinned while mjlab installs: left free, pip
# takes the newest torchvision (rsl-rl-lib wants one), which asks for a newer torch and so replaces the
# one just chosen. mjlab 1.6.0 needs Python 3.10 to 3.13 (PYTHON=python3.12 picks one).
MJLAB_VENV := .venv-mjlab
MJLAB_TORCH ?= torch
MJLAB_TORCH_INDEX ?=
mjlab-env:
	test -x $(MJLAB_VENV)/bin/python || $(PYTHON) -m venv $(MJLAB_VENV)
	$(MJLAB_VENV)/bin/python -m pip install -q $(if $(MJLAB_TORCH_INDEX),--index-url $(MJLAB_TORCH_INDEX)) "$(MJLAB_TORCH)"
	$(MJLAB_VENV)/bin/python -m pip install -q mjlab==1.6.0 \
		"torch==$$($(MJLAB_VENV)/bin/python -c 'import torch; print(torch.__version__.split("+")[0])')"
	$(MJLAB_VENV)/bin/python -c "import importlib.metadata as m; print('mjlab', m.version('mjlab'), 'ready in $(MJLAB_VENV)')"

clean:
	rm -rf $(VENV) out build .pytest_cache .mypy_cache .ruff_cache
