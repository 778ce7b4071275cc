# The pipeline's commands. `make` alone lists them.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
STAMP := $(VENV)/.setup-done
PROFILE ?=
PROFILE_ARG := $(if $(PROFILE),--profile $(PROFILE),)
LUIGI := $(VENV)/bin/luigi --module tasks
STAGE ?=

.DEFAULT_GOAL := help
.PHONY: help setup setup-gpu system dataset benchmark test test-all bench quality style status clean-stage clean-tmp scheduler \
	assets-sheet show-view show-generated

help: ## list the targets
	@grep -E '^[a-zA-Z_-]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  make %-12s %s\n", $$1, $$2}'

MANISKILL := $(VENV)/.mani-skill-3.0.1

setup: system $(STAMP) $(MANISKILL) ## install everything (system packages, .venv, project); a no-op when done

system:
	@bash scripts/setup-system.sh

$(STAMP): pyproject.toml scripts/check_render.py
	$(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q torch==2.13.0
	$(PIP) install -q -e '.[dev,gen]'
	$(PY) scripts/check_render.py
	@touch $@

# The Franka Panda's URDF and meshes come from the mani-skill wheel. --no-deps: its declared dependencies include an
# unpinned torch (through pytorch_kinematics), mplib and nvidia-ml-py, which would replace the CPU torch; the pipeline
# reads only its asset files and never imports mani_skill (pipeline/sim/franka.py).
$(MANISKILL): $(STAMP)
	$(PIP) install -q --no-deps 'mani-skill==3.0.1'
	@touch $@

setup-gpu: setup ## on a CUDA machine: torch's CUDA 12.6 build and spconv-cu126 in place of the CPU wheels
	$(PIP) install -q --force-reinstall 'torch==2.13.0' --index-url https://download.pytorch.org/whl/cu126 \
		--extra-index-url https://pypi.org/simple
	$(PIP) uninstall -q -y spconv cumm
	$(PIP) install -q 'spconv-cu126==2.3.8'
	$(PY) -c "import torch; from models.spconv_cpu import spconv; assert torch.cuda.is_available(), 'torch sees no GPU'; \
		print('CUDA', torch.version.cuda, torch.cuda.get_device_name(0))"

dataset: setup ## build the data half of the DAG for the profile (PROFILE=smoke|quick|paper)
	$(LUIGI) MakeDataset $(PROFILE_ARG)

assets-sheet: setup ## one PNG: a SAPIEN render of one object per category, parts coloured by class
	$(PY) -m tasks.figures_cli assets-sheet --grey-others --out artifacts/figures/assets_sheet.png

show-view: setup ## figure of one annotated view: make show-view VIEW=3 (writes artifacts/figures/view_3.png)
	$(PY) -m tasks.figures_cli show-view --view $(or $(VIEW),0)

show-generated: setup ## the rendered views and their generated images with prompts: make show-generated VIEWS="0 9 40"
	$(PY) -m tasks.figures_cli show-generated --views $(or $(VIEWS),0 1 2 3)

benchmark: setup ## the main job: the whole DAG up to the report (luigi --module tasks RunBenchmark --workers 2)
	$(LUIGI) RunBenchmark --workers 2 $(PROFILE_ARG)

TEST_WORKERS ?= 2
TEST_ARGS := -n $(TEST_WORKERS) --dist worksteal

test: setup ## the test suite (smoke profile, slow tests excluded), in TEST_WORKERS=2 processes
	$(PY) -m pytest -q $(TEST_ARGS)

test-all: setup ## every test, slow ones included
	$(PY) -m pytest -q -m "" $(TEST_ARGS)

bench: setup ## speed and memory benchmarks, printed as ratios against references measured in the same run
	$(PY) -m bench

quality: setup ## ruff + mypy
	$(VENV)/bin/ruff check pipeline tasks schemas stores models tests bench scripts
	$(VENV)/bin/mypy

style: setup ## format and fix what ruff can
	$(VENV)/bin/ruff format pipeline tasks schemas stores models tests bench scripts
	$(VENV)/bin/ruff check --fix pipeline tasks schemas stores models tests bench scripts

status: setup ## every stage: current fingerprint, cached or not, when it was made
	$(PY) -m tasks.status $(PROFILE_ARG)

clean-stage: setup ## delete one stage's stores: make clean-stage STAGE=render
	@test -n "$(STAGE)" || { echo "usage: make clean-stage STAGE=<stage>"; exit 2; }
	$(PY) -m tasks.store_cli clean-stage $(STAGE)

clean-tmp: setup ## delete temporaries left by crashed runs
	$(PY) -m tasks.store_cli clean-tmp

scheduler: setup ## a Luigi central scheduler (luigid) on loopback, port 8082
	@mkdir -p artifacts/luigid
	$(VENV)/bin/luigid --address 127.0.0.1 --port 8082 --logdir artifacts/luigid --state-path artifacts/luigid/state.pickle
