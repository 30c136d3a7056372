# Two commands on a fresh clone: `make demo` and `make test`. Each sets up .venv by itself.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.robostriker-installed
DEMO_OUT ?= out/demo
SRC := mocap retarget skills strategy cli data tests benchmarks tools

.PHONY: venv demo test test-all check typecheck fmt bench constraints clean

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

clean:
	rm -rf $(VENV) out build .pytest_cache .mypy_cache .ruff_cache
