# mldenv: every target sets up what it needs, so on a fresh machine `make test` and
# `make main` are all it takes. `make help` lists the targets.

PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.deps-stamp
BUILD_STAMP := $(VENV)/.build-stamp
RUST_SOURCES := $(shell find rust/src -name '*.rs') Cargo.toml
PY_SOURCES := $(shell find python/mldenv -name '*.py' -o -name '*.pyi')

.DEFAULT_GOAL := help
.PHONY: help setup build-dev test test-rust test-python lint bench bench-rust bench-python bench-env bench-train bench-perception perception main clean

help: ## Show this help
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk 'BEGIN {FS = ":.*## "}; {printf "  %-14s %s\n", $$1, $$2}'

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet "maturin>=1.7,<2"
	touch $@

setup: $(STAMP) ## Create the virtual environment with maturin

$(BUILD_STAMP): $(STAMP) $(RUST_SOURCES) $(PY_SOURCES)
	VIRTUAL_ENV=$(abspath $(VENV)) $(VENV)/bin/maturin develop --release --extras test,lint,bench,ray,viewer
	touch $@

build-dev: $(BUILD_STAMP) ## Build the extension (release) into the venv, with test, lint, bench, ray and viewer extras

test: test-rust test-python ## Run every test: cargo test, then pytest

test-rust: ## Unit and property tests of the Rust kernels
	cargo test

test-python: $(BUILD_STAMP) ## Oracle, bad-input and binding tests
	$(PY) -m pytest

lint: $(BUILD_STAMP) ## rustfmt, clippy (with and without the binding), ruff, mypy, stubtest
	cargo fmt --check
	cargo clippy --all-targets -- -D warnings
	cargo clippy --features python --all-targets -- -D warnings
	$(VENV)/bin/ruff check python tests
	$(VENV)/bin/ruff format --check python tests
	$(VENV)/bin/mypy
	$(PY) -m mypy.stubtest mldenv._core

bench: bench-rust bench-python bench-env ## The kernels, the geometry peers and the env against panda-gym (camera, perception, train: their own targets)

bench-rust: ## criterion benchmarks of the kernels at 2k / 20k / 100k points, and of the ray-cast camera
	cargo bench --bench geometry --bench render

bench-python: $(BUILD_STAMP) ## mldenv against scikit-learn, dbscan, open3d, SciPy and NumPy; writes bench-results/geometry.md
	-$(PY) -m pip install --quiet open3d
	mkdir -p bench-results
	$(PY) -m mldenv.bench geometry --output bench-results/geometry.md

main: $(BUILD_STAMP) ## The main job: the paper's experiment (mldenv reproduce), written to results/
	$(VENV)/bin/mldenv reproduce --output results

PERC := results/perception
PREVIOUS := python/mldenv/assets/perception/previous/pointnet.pt
HELD_OUT := val close val-pybullet close-pybullet composites
perception: $(BUILD_STAMP) ## The shipped segmenters (the cell's, the table's): datasets, training, held-out evaluation (results/perception)
	$(VENV)/bin/mldenv dataset --output $(PERC)/data/train --scenes 480 --composites 320 --seed 0 --pixel-jitter
	$(VENV)/bin/mldenv dataset --output $(PERC)/data/val --scenes 100 --composites 0 --seed 1000
	$(VENV)/bin/mldenv dataset --output $(PERC)/data/close --scenes 100 --composites 0 --seed 2000 --close-fraction 1.0
	$(VENV)/bin/mldenv dataset --output $(PERC)/data/val-pybullet --scenes 100 --composites 0 --seed 1000 --camera-backend pybullet
	$(VENV)/bin/mldenv dataset --output $(PERC)/data/close-pybullet --scenes 100 --composites 0 --seed 2000 --close-fraction 1.0 --camera-backend pybullet
	$(VENV)/bin/mldenv dataset --output $(PERC)/data/composites --scenes 0 --composites 100 --seed 3000
	$(VENV)/bin/mldenv perception train --config python/mldenv/assets/perception/train.toml --dataset $(PERC)/data/train --val-dataset $(PERC)/data/val --run-dir $(PERC)/run --threads 2
	$(VENV)/bin/mldenv perception eval --model $(PERC)/run/model.pt --dataset $(PERC)/data/val --output $(PERC)/eval-val
	$(VENV)/bin/mldenv perception compare --output $(PERC)/compare \
	  --model cell+filter=$(PERC)/run/model.pt --model cell=$(PERC)/run/model.pt@none \
	  --model previous+filter=$(PREVIOUS)@0.02 --model previous=$(PREVIOUS) \
	  $(foreach d,$(HELD_OUT),--dataset $(d)=$(PERC)/data/$(d))
	$(VENV)/bin/mldenv perception agreement --model $(PERC)/run/model.pt --episodes 25 --output $(PERC)/agreement-rust.json
	$(VENV)/bin/mldenv perception agreement --model $(PERC)/run/model.pt --episodes 25 --camera-backend pybullet --output $(PERC)/agreement-pybullet.json
	$(VENV)/bin/mldenv perception agreement --model $(PREVIOUS) --episodes 25 --output $(PERC)/agreement-previous.json
	$(VENV)/bin/mldenv perception table-dataset --output $(PERC)/table/train --shifts 60 --frames 20 --every 3 --seed 0
	$(VENV)/bin/mldenv perception table-dataset --output $(PERC)/table/val --shifts 15 --frames 20 --every 3 --seed 1000
	$(VENV)/bin/mldenv perception train --config python/mldenv/assets/perception/table/train.toml --dataset $(PERC)/table/train --val-dataset $(PERC)/table/val --run-dir $(PERC)/table/run --self-filter none --threads 2
	$(VENV)/bin/mldenv perception eval --model $(PERC)/table/run/model.pt --dataset $(PERC)/table/val --output $(PERC)/table/eval-val --self-filter none

bench-env: $(BUILD_STAMP) ## env steps/s, simulated s per wall s against panda-gym, share in stepSimulation
	$(PY) -m mldenv.bench env --steps 500

bench-perception: $(BUILD_STAMP) ## env steps per obstacle source with a per-stage breakdown; PointNet inference
	$(PY) -m mldenv.bench perception

bench-train: $(BUILD_STAMP) ## PPO + LSTM against PPO + MLP training speed, env vs SB3 shares
	$(PY) -m mldenv.bench train

clean: ## Remove the venv and build outputs
	rm -rf $(VENV) target
