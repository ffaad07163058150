# plausible: physics-informed scene estimation and sketch-based object capture.
# `make help` lists the targets.
SHELL := bash
.SHELLFLAGS := -euo pipefail -c
.DEFAULT_GOAL := help
MAKEFLAGS += --no-builtin-rules

PYTHON_SYS ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PLAUSIBLE := $(VENV)/bin/plausible
STAMP := $(VENV)/.installed
SAMPLE := data/sample

DATASET ?=
OUT ?= out/run
SPLIT ?= test
METHOD ?= pipf
WORKERS ?=
SEED ?= 0
SCENES ?= 5
ARGS ?=

export PYOPENGL_PLATFORM := egl
export RAY_USAGE_STATS_ENABLED := 0
export RERUN_ANALYTICS := false

SYSTEM_PACKAGES := libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri libopengl0 libgomp1 libusb-1.0-0

.PHONY: help system-deps venv sample-data dataset run-job eval compare report test lint format bench clean

help: ## list the targets
	@grep -hE '^[a-zA-Z_-]+:.*?## ' $(MAKEFILE_LIST) | awk -F':.*?## ' '{printf "  %-18s %s\n", $$1, $$2}'
	@echo "variables: DATASET=dir OUT=dir SPLIT=$(SPLIT) METHOD=$(METHOD) WORKERS=n SEED=$(SEED) SCENES=$(SCENES) ARGS='extra options'"

system-deps: ## install the system libraries (EGL/Mesa for headless pyrender, libusb for open3d) when missing
	@missing=""; for p in $(SYSTEM_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing system packages:$$missing"; \
	  SUDO=""; [ "$$(id -u)" = 0 ] || SUDO=sudo; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

venv: $(STAMP) ## create .venv with the pinned Python packages

$(STAMP): requirements.txt requirements-nodeps.txt pyproject.toml | system-deps
	@echo "creating $(VENV) with $$($(PYTHON_SYS) --version)"
	$(PYTHON_SYS) -m venv $(VENV)
	@echo "installing the pinned packages of requirements.txt (a few minutes the first time)"
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r requirements.txt
	@echo "installing pyrender without its PyOpenGL pin (requirements-nodeps.txt), then plausible itself (editable)"
	$(PY) -m pip install -q --no-deps -r requirements-nodeps.txt
	$(PY) -m pip install -q --no-deps -e . >$(VENV)/install-plausible.log 2>&1 || { cat $(VENV)/install-plausible.log; exit 1; }
	touch $@

sample-data: $(SAMPLE)/dataset_info.json ## build the small embedded sample dataset (one scene per category)

$(SAMPLE)/dataset_info.json: $(STAMP) plausible/jobs/synth_cuboids.py
	$(PLAUSIBLE) generate cuboids --out $(SAMPLE) --scenes-per-category 1 --seed $(SEED)

dataset: $(STAMP) ## generate cuboid scenes: DATASET=dir (default data/cuboids) SCENES per category
	$(PLAUSIBLE) generate cuboids --out $(or $(DATASET),data/cuboids) --scenes-per-category $(SCENES) --seed $(SEED)

run-job: $(STAMP) ## estimate poses: DATASET=dir (default: the sample dataset) OUT=dir METHOD WORKERS
	@if [ -z "$(DATASET)" ]; then $(MAKE) --no-print-directory sample-data; fi
	$(PLAUSIBLE) estimate --dataset $(or $(DATASET),$(SAMPLE)) --out $(OUT) --split $(SPLIT) \
	  --method $(METHOD) --seed $(SEED) $(if $(WORKERS),--workers $(WORKERS)) $(ARGS)

eval: $(STAMP) ## evaluate a run's BOP CSV per category/role (errors, plausibility): DATASET OUT METHOD
	$(PLAUSIBLE) evaluate --dataset $(or $(DATASET),$(SAMPLE)) --out $(OUT) --method $(METHOD) --split $(SPLIT)

METHODS ?= pipf pimcpf pimcmc pf icp
compare: $(STAMP) ## run every method of METHODS on DATASET into OUT/<method>/, then the report
	@if [ -z "$(DATASET)" ]; then $(MAKE) --no-print-directory sample-data; fi
	for m in $(METHODS); do \
	  $(PLAUSIBLE) estimate --dataset $(or $(DATASET),$(SAMPLE)) --out $(OUT)/$$m --split $(SPLIT) \
	    --method $$m --seed $(SEED) $(if $(WORKERS),--workers $(WORKERS)) $(ARGS) || [ $$? -eq 3 ]; \
	done
	$(MAKE) --no-print-directory report DATASET=$(or $(DATASET),$(SAMPLE)) OUT=$(OUT)

report: $(STAMP) ## Table I for every method in OUT/<method>/ beside the paper, with plots: DATASET OUT
	$(PLAUSIBLE) report --dataset $(or $(DATASET),$(SAMPLE)) --out $(OUT)

test: $(STAMP) ## run the test suite (real pybullet, pyrender/EGL, 2-worker Ray), the layer contracts included
	$(PY) -m pytest -q $(ARGS)

lint: $(STAMP) ## ruff (lint and format check) and the import contracts between the layers (pyproject.toml)
	$(VENV)/bin/ruff check plausible tests bench
	$(VENV)/bin/ruff format --check plausible tests bench
	$(VENV)/bin/lint-imports

format: $(STAMP) ## apply ruff's fixes and formatting
	$(VENV)/bin/ruff check --fix plausible tests bench
	$(VENV)/bin/ruff format plausible tests bench

bench: $(STAMP) ## benchmark particle evaluations/s and the time split, 1 and 2 workers
	$(PY) -m bench.bench_evaluations $(ARGS)

.PHONY: bench-peer
bench-peer: $(STAMP) ## evals/s per core on the Blender peer's scene vs the peer (runs when `apt-get install -y blender python3-numpy` is done; PEER_INSTALL=1 does it)
	@if [ "$(PEER_INSTALL)" = 1 ] && ! dpkg -s blender python3-numpy >/dev/null 2>&1; then \
	  SUDO=""; [ "$$(id -u)" = 0 ] || SUDO=sudo; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq blender python3-numpy; \
	fi
	LP_NUM_THREADS=1 OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 $(PY) -m bench.bench_peer --seed $(SEED) $(ARGS)

clean: ## remove outputs and generated data (keeps .venv)
	rm -rf out data .pytest_cache

# --- catalogue
# Stroke-annotated objects -> completed clouds, closed meshes and their properties
# (OUT/catalogue/). Jobs: plausible/jobs/build_catalogue.py, plausible/jobs/eval_catalogue.py;
# generator: plausible/jobs/synth_strokes.py.
CAT_DATA := data/strokes
ANNOTATIONS ?= 50

.PHONY: catalogue-dataset run-catalogue eval-catalogue bench-catalogue

catalogue-dataset: $(STAMP) ## generate stroke-annotated scenes: DATASET=dir (default data/strokes) ANNOTATIONS=50
	$(PLAUSIBLE) generate strokes --out $(or $(DATASET),$(CAT_DATA)) --annotations $(ANNOTATIONS) --seed $(SEED)

run-catalogue: $(STAMP) ## build the object catalogue: DATASET=dir (default: generated data/strokes) OUT=dir WORKERS
	@if [ -z "$(DATASET)" ] && [ ! -f $(CAT_DATA)/dataset_info.json ]; then $(MAKE) --no-print-directory catalogue-dataset; fi
	$(PLAUSIBLE) catalogue --dataset $(or $(DATASET),$(CAT_DATA)) --out $(OUT) --split $(SPLIT) \
	  --seed $(SEED) --workers $(or $(WORKERS),2) $(ARGS)

eval-catalogue: $(STAMP) ## score a catalogue against ground truth: DATASET=dir OUT=dir -> OUT/catalogue/eval.md
	$(PLAUSIBLE) evaluate-catalogue --dataset $(or $(DATASET),$(CAT_DATA)) --out $(OUT) --split $(SPLIT)

bench-catalogue: $(STAMP) ## generate ANNOTATIONS annotations, build and evaluate the catalogue, print the table
	$(PY) -m bench.bench_catalogue --annotations $(ANNOTATIONS) --seed $(SEED) $(if $(WORKERS),--workers $(WORKERS)) $(ARGS)
