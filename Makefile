# Two commands matter: `make demo` and `make test`. Both set up .venv first when
# needed and are no-ops for set-up when nothing changed.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.setup-done
export MUJOCO_GL ?= osmesa

.PHONY: setup test demo bench lint clean

setup: $(STAMP)

$(STAMP): pyproject.toml constraints.txt Makefile
	@bash .ci/system-deps
	@$(PY) -m pip --version >/dev/null 2>&1 || $(PYTHON) -m venv --clear $(VENV)
	@$(PY) -m pip install -qq --upgrade pip
	@# The CPU build of torch lies on this disk; an unpinned torch would pull CUDA.
	@$(PY) -c "import torch" 2>/dev/null || $(PY) -m pip install -qq torch==2.13.0
	@# constraints.txt: the versions the figures were measured with (MuJoCo 4.0.1 among them).
	@$(PY) -m pip install -qq -c constraints.txt -e '.[dev,imitation]'
	@touch $(STAMP)
	@echo "setup: $(VENV) is ready"

test: setup
	$(PY) -m pytest -q

demo: setup
	$(PY) -m teleop.run --input assets/recordings/demo.npz --out runs/demo --overwrite
	@echo "demo: video in runs/demo/video.mp4, metrics in runs/demo/metrics.json"

# Every benchmark, each in its own process, one after the other (a few minutes on 2 cores):
# assets/results/bench.json and the bench section of RESULTS.md. Run it on an idle machine.
bench: setup
	$(PY) -m teleop.bench

lint: setup
	$(VENV)/bin/ruff check estimator teleop tests
	$(VENV)/bin/ruff format --check estimator teleop tests

clean:
	rm -rf $(VENV) runs .pytest_cache
