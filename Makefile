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

$(SAMPLE)/dataset_info.json: $(STAMP) plausible/jobs/generate/cuboids.py
	$(PLAUSIBLE) generate cuboids --out $(SAMPLE) --scenes-per-category 1 --seed $(SEED)

dataset: $(STAMP) ## generate realistic cuboid scenes: DATASET=dir (default data/cuboids) SCENES per category, ARGS='--profile tabletop --no-extrinsics --random-model-axes'
	$(PLAUSIBLE) generate cuboids --out $(or $(DATASET),data/cuboids) --scenes-per-category $(SCENES) --seed $(SEED) $(ARGS)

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

.PHONY: overlay
overlay: $(STAMP) ## draw each estimate's silhouette over its RGB image -> OUT/overlays/: DATASET OUT
	$(PLAUSIBLE) overlay --dataset $(or $(DATASET),$(SAMPLE)) --out $(OUT) --split $(SPLIT)

report: $(STAMP) ## Table I for every method in OUT/<method>/ beside the paper, with plots: DATASET OUT
	$(PLAUSIBLE) report --dataset $(or $(DATASET),$(SAMPLE)) --out $(OUT)

test: $(STAMP) browser-deps ## run the test suite (real pybullet, pyrender/EGL, 2-worker Ray, headless chromium), the layer contracts included; the 25 slowest listed
	$(PY) -m pytest -q --durations=25 $(ARGS)

lint: $(STAMP) ## ruff (lint and format check) and the import contracts between the layers (pyproject.toml)
	$(VENV)/bin/ruff check plausible tests bench
	$(VENV)/bin/ruff format --check plausible tests bench
	$(VENV)/bin/lint-imports

format: $(STAMP) ## apply ruff's fixes and formatting
	$(VENV)/bin/ruff check --fix plausible tests bench
	$(VENV)/bin/ruff format plausible tests bench

# The benches measure on held-out seeds (1000-1999, bench/seeds.py; tune on 0-999) and say which they used.
BENCH_SEED ?= 1000

bench: $(STAMP) ## benchmark particle evaluations/s (each scene hypothesis projected whole: hold_unmoved and the support tree off) and the time split, 1 and 2 workers, on BENCH_SEED's clutter
	$(PY) -m bench.bench_evaluations --seed $(BENCH_SEED) $(ARGS)

.PHONY: bench-driver
bench-driver: $(STAMP) ## the driver and output path on 1k/10k/100k synthetic images (stub, no physics): time, peak memory
	@if [ ! -f $(SAMPLE)/dataset_info.json ]; then $(MAKE) --no-print-directory sample-data; fi
	$(PY) -m bench.bench_driver --models-from $(SAMPLE) $(ARGS)

.PHONY: bench-scheduler
bench-scheduler: $(STAMP) ## the real estimate job through the Ray driver on 1k/10k repeated images (cheap PF budget, WORKERS, default 2, BENCH_SEED): driver CPU/image, driver RSS, 10k/1k ratios (tens of minutes on 2 cores)
	$(PY) -m bench.bench_scheduler --seed $(BENCH_SEED) $(if $(WORKERS),--workers $(WORKERS)) $(ARGS)

.PHONY: bench-peer
bench-peer: $(STAMP) ## evals/s per core on the Blender peer's scene vs the peer (runs when `apt-get install -y blender python3-numpy` is done; PEER_INSTALL=1 does it)
	@if [ "$(PEER_INSTALL)" = 1 ] && ! dpkg -s blender python3-numpy >/dev/null 2>&1; then \
	  SUDO=""; [ "$$(id -u)" = 0 ] || SUDO=sudo; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq blender python3-numpy; \
	fi
	LP_NUM_THREADS=1 OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 $(PY) -m bench.bench_peer --seed $(BENCH_SEED) $(ARGS)

.PHONY: bench-clutter
CLUTTER_SEED ?= $(BENCH_SEED)
bench-clutter: $(STAMP) ## issue 13's measurement on held-out realistic clutter, with and without extrinsics, failed images counted wrong: CLUTTER_SEED (1000-1999: measure, never tune) SCENES WORKERS OUT (default out/bench-clutter) ARGS='--particles N --iterations T --config FILE.json --categories clutter6,clutter8 --reuse'
	$(PY) -m bench.bench_clutter --out $(if $(filter out/run,$(OUT)),out/bench-clutter,$(OUT)) --seed $(CLUTTER_SEED) \
	  --scenes-per-category $(SCENES) $(if $(WORKERS),--workers $(WORKERS)) $(ARGS)

.PHONY: bench-sequences
FRAMES ?=
OBJECTS ?=
bench-sequences: $(STAMP) ## issue 24: sequences tracked frame by frame vs every frame alone (2 workers each), errors (an instance reported away, invented or failed counts wrong), evaluations and time per frame, events, presence: BENCH_SEED (held out: 1000-1999) SCENES (default 3 here) FRAMES (10) OBJECTS (4) WORKERS OUT (default out/bench-sequences) ARGS='--particles N --iterations T --per-frame --width 320 --height 240'
	$(PY) -m bench.bench_sequences --out $(if $(filter out/run,$(OUT)),out/bench-sequences,$(OUT)) --seed $(BENCH_SEED) \
	  $(if $(filter command line environment,$(origin SCENES)),--scenes $(SCENES)) $(if $(FRAMES),--frames $(FRAMES)) \
	  $(if $(OBJECTS),--objects $(OBJECTS)) $(if $(WORKERS),--workers $(WORKERS)) $(ARGS)

.PHONY: bench-real
REAL ?= ../shared/real
bench-real: $(STAMP) ## issue 30's measurement on the real frames of REAL (default ../shared/real): estimate each *_bop frame (WORKERS, default 2), evaluate, one line per frame (2D boxes, ground truth, relations, plausibility, explained share, seconds) and PASS/FAIL: OUT (default out/bench-real) ARGS='--reuse' or plausible estimate options ('--config my.json')
	$(PY) -m bench.bench_real --real $(REAL) --out $(if $(filter out/run,$(OUT)),out/bench-real,$(OUT)) \
	  --workers $(or $(WORKERS),2) $(ARGS)

clean: ## remove outputs and generated data (keeps .venv)
	rm -rf out data .pytest_cache

# --- catalogue
# Stroke-annotated objects -> completed clouds, closed meshes and their properties
# (OUT/catalogue/). Jobs: plausible/jobs/catalogue/job.py, plausible/jobs/evaluate/catalogue.py;
# generator: plausible/jobs/generate/strokes.py.
CAT_DATA := data/strokes
ANNOTATIONS ?= 50

.PHONY: catalogue-dataset run-catalogue eval-catalogue bench-catalogue annotate browser-deps

catalogue-dataset: $(STAMP) ## generate stroke-annotated scenes: DATASET=dir (default data/strokes) ANNOTATIONS=50 PROFILE=realistic
	$(PLAUSIBLE) generate strokes --out $(or $(DATASET),$(CAT_DATA)) --annotations $(ANNOTATIONS) --seed $(SEED) \
	  $(if $(PROFILE),--profile $(PROFILE))

run-catalogue: $(STAMP) ## build the object catalogue: DATASET=dir (default: generated data/strokes) OUT=dir WORKERS
	@if [ -z "$(DATASET)" ] && [ ! -f $(CAT_DATA)/dataset_info.json ]; then $(MAKE) --no-print-directory catalogue-dataset; fi
	$(PLAUSIBLE) catalogue --dataset $(or $(DATASET),$(CAT_DATA)) --out $(OUT) --split $(SPLIT) \
	  --seed $(SEED) --workers $(or $(WORKERS),2) $(ARGS)

eval-catalogue: $(STAMP) ## score a catalogue against ground truth: DATASET=dir OUT=dir -> OUT/catalogue/eval.md
	$(PLAUSIBLE) evaluate-catalogue --dataset $(or $(DATASET),$(CAT_DATA)) --out $(OUT) --split $(SPLIT)

bench-catalogue: $(STAMP) ## generate ANNOTATIONS annotations (PROFILE=realistic|close|multiview|anyview|anyview_multi|careless|careless_multi, BENCH_SEED), build the catalogue with VIEWS=1,2,4 fused views, print the tables
	$(PY) -m bench.bench_catalogue --annotations $(ANNOTATIONS) --seed $(BENCH_SEED) $(if $(WORKERS),--workers $(WORKERS)) \
	  $(if $(PROFILE),--profile $(PROFILE)) $(if $(VIEWS),--views $(VIEWS)) $(ARGS)

# --- the stroke-drawing page (plausible/jobs/catalogue/annotate/): people annotate, the catalogue job extracts
PORT ?= 8765
BROWSER_PACKAGES := chromium chromium-driver

annotate: $(STAMP) ## serve the stroke-drawing page on 127.0.0.1 (URL with a token): DATASET=dir [PORT=8765] [OUT=dir: strokes saved there]
	@if [ -z "$(DATASET)" ]; then echo "usage: make annotate DATASET=dir [PORT=8765] [OUT=dir]" >&2; exit 2; fi
	$(PLAUSIBLE) annotate --dataset $(DATASET) --port $(PORT) --seed $(SEED) $(if $(filter command line environment,$(origin OUT)),--out $(OUT)) $(ARGS)

browser-deps: ## install Debian's chromium and chromedriver for the page's browser tests when missing (without apt they are skipped)
	@missing=""; for p in $(BROWSER_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  if command -v apt-get >/dev/null 2>&1; then \
	    echo "installing for the browser tests:$$missing"; \
	    SUDO=""; [ "$$(id -u)" = 0 ] || SUDO="sudo -n"; \
	    { $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; } \
	      || echo "warning: could not install$$missing: the browser tests will be skipped"; \
	  else echo "warning: no apt-get here: the browser tests (chromium) will be skipped"; fi; \
	fi

# --- the whole path: stroke capture -> catalogue -> models -> poses in mesh clutter -> errors
# Jobs: plausible/jobs/catalogue/to_models.py, plausible/jobs/generate/meshes.py. The capture set's
# obj_ids must be the clutter set's (the defaults below are), else MAPPING='{"<annotation_id>": obj_id}' file.
PIPE_DATA := data/pipeline
PIPE_STROKE_KINDS := duck,mug,teddy,bunny,lego,cylinder,box
PIPE_MESH_KINDS := duck,mug,teddy,bunny,lego,can,box
PIPE_ANNOTATIONS ?= 14
PIPE_SCENES ?= 3
CAPTURE ?=
MAPPING ?=
PIPE_OUT = $(if $(filter out/run,$(OUT)),out/pipeline,$(OUT))
PIPE_CAPTURE = $(or $(CAPTURE),$(PIPE_DATA)/strokes)
PIPE_DATASET = $(or $(DATASET),$(PIPE_DATA)/meshes)

.PHONY: mesh-dataset run-pipeline

mesh-dataset: $(STAMP) ## generate mesh-clutter scenes (stacked, leaning, touching): DATASET=dir (default data/meshes) SCENES SEED ARGS
	$(PLAUSIBLE) generate meshes --out $(or $(DATASET),data/meshes) --scenes $(SCENES) --seed $(SEED) $(ARGS)

$(PIPE_DATA)/strokes/dataset_info.json: | $(STAMP)
	$(PLAUSIBLE) generate strokes --out $(PIPE_DATA)/strokes --profile close --kinds $(PIPE_STROKE_KINDS) \
	  --annotations $(PIPE_ANNOTATIONS) --seed $(SEED) --quiet

$(PIPE_DATA)/meshes/dataset_info.json: | $(STAMP)
	$(PLAUSIBLE) generate meshes --out $(PIPE_DATA)/meshes --kinds $(PIPE_MESH_KINDS) --scenes $(PIPE_SCENES) \
	  --seed $$(( $(SEED) + 1 )) --quiet

run-pipeline: $(STAMP) ## catalogue from CAPTURE=strokes_dataset, its meshes as models, poses in DATASET=clutter_dataset with them and with the true ones, errors: OUT (default out/pipeline) MAPPING WORKERS ARGS
	@if [ -z "$(CAPTURE)" ]; then $(MAKE) --no-print-directory $(PIPE_DATA)/strokes/dataset_info.json; fi
	@if [ -z "$(DATASET)" ]; then $(MAKE) --no-print-directory $(PIPE_DATA)/meshes/dataset_info.json; fi
	$(PLAUSIBLE) catalogue --dataset $(PIPE_CAPTURE) --out $(PIPE_OUT) --seed $(SEED) --workers $(or $(WORKERS),2) \
	  --no-recordings || [ $$? -eq 3 ]
	$(PLAUSIBLE) catalogue-to-models $(PIPE_OUT) $(PIPE_OUT)/models $(if $(MAPPING),--mapping $(MAPPING))
	$(PLAUSIBLE) estimate --dataset $(PIPE_DATASET) --out $(PIPE_OUT) --models $(PIPE_OUT)/models --split $(SPLIT) \
	  --method $(METHOD) --seed $(SEED) $(if $(WORKERS),--workers $(WORKERS)) $(ARGS) || [ $$? -eq 3 ]
	$(PLAUSIBLE) estimate --dataset $(PIPE_DATASET) --out $(PIPE_OUT)/true_models --split $(SPLIT) \
	  --method $(METHOD) --seed $(SEED) $(if $(WORKERS),--workers $(WORKERS)) $(ARGS) || [ $$? -eq 3 ]
	@echo "== catalogue meshes ($(PIPE_OUT)), scored against the true meshes"
	$(MAKE) --no-print-directory eval DATASET=$(PIPE_DATASET) OUT=$(PIPE_OUT)
	@echo "== true meshes ($(PIPE_OUT)/true_models)"
	$(MAKE) --no-print-directory eval DATASET=$(PIPE_DATASET) OUT=$(PIPE_OUT)/true_models
	$(PY) -m plausible.jobs.evaluate.model_gap $(PIPE_OUT) --dataset $(PIPE_DATASET) --method $(METHOD) --split $(SPLIT)
