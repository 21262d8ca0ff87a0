# Apprenticeship-learning pipeline. Every stage is a real file target (mk/stages.mk, generated from
# the stage registry) whose prerequisites are the upstream artifacts and the stage's own parameter
# file (runs/<name>/params/<stage>.toml), which `irl configure` rewrites only when that stage's config sections change. Make decides by mtime when
# to ask; the command itself decides by content (runs/<name>/stamps/) whether there is work to do.
# `make run` is `irl pipeline`: the same stages and the same skipping, in one process whose rollout
# workers start once (starting torch, the simulator and the workers nine times cost about 20 s).
SHELL := bash
.SHELLFLAGS := -eu -o pipefail -c
.DELETE_ON_ERROR:
.DEFAULT_GOAL := help
MAKEFLAGS += --no-print-directory

CONFIG ?= configs/reach.toml
RUN ?= runs/$(basename $(notdir $(CONFIG)))
PYTHON ?= python3
VENV ?= .venv
IRL := $(VENV)/bin/irl
INSTALLED := $(VENV)/.installed

P := $(RUN)/params
# The stage targets (expert, task-only, demos, features, bc, learn, evaluate, transfer, report) and
# their file rules, generated from the stage registry (irl/stages.py).
include mk/stages.mk
.PHONY: $(STAGE_TARGETS)

.PHONY: help install install-peers run status sweep curve test test-slow test-all test-peers lint bench generated

## help     : list the targets
help:
	@grep -hE '^## ' $(MAKEFILE_LIST) | sed 's/^## /  make /'
	@echo "  variables: CONFIG=$(CONFIG) RUN=$(RUN)"

## install  : create the venv (.venv, or VENV=...) and install the project, Ray and the dev tools (on demand)
install: $(INSTALLED)
$(INSTALLED): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --upgrade pip
	$(VENV)/bin/pip install --quiet -e '.[dev,sweep]'
	touch $@

## install-peers: add GAIL and AIRL (imitation 1.0.1, without its outdated pins) for `make peers`
IMITATION := imitation==1.0.1
PEERS_INSTALLED := $(VENV)/.peers-installed
install-peers: $(PEERS_INSTALLED)
$(PEERS_INSTALLED): $(INSTALLED)
	$(VENV)/bin/pip install --quiet -e '.[dev,sweep,peers]'
	$(VENV)/bin/pip install --quiet --no-deps $(IMITATION)
	touch $@

$(PARAMS) &: $(CONFIG) | $(INSTALLED)
	@$(IRL) configure --config $(CONFIG) --run-dir $(RUN)

## run      : the whole pipeline on CONFIG into RUN, rebuilding only what is stale (one process)
run: $(PARAMS)
	$(IRL) pipeline --run-dir $(RUN)

## status   : which stages of RUN are up to date
status: | $(INSTALLED)
	@$(IRL) status --run-dir $(RUN)

## sweep    : one pipeline per seed of SEEDS as Ray tasks -> RUN/seeds/<seed>/, RUN/sweep/ (WITH_TRANSFER=1: each seed's transfer too)
SEEDS ?= 0-4
sweep: | $(INSTALLED)
	$(IRL) sweep --config $(CONFIG) --run-dir $(RUN) --seeds $(SEEDS)$(if $(WITH_TRANSFER), --transfer)

## curve    : the demonstration curve: SEEDS x N demonstrations -> RUN/grid/demos.episodes=<n>/, RUN/sweep/
N ?= 1,2,5,10,100
curve: | $(INSTALLED)
	$(IRL) sweep --config $(CONFIG) --run-dir $(RUN) --seeds $(SEEDS) --grid demos.episodes=$(N)

## test     : the fast suite in two processes (about 2.5 minutes on 2 idle cores), its 15 slowest tests listed
test: | $(INSTALLED)
	$(VENV)/bin/python -m pytest -n 2 --dist loadfile --durations=15

## test-slow: only the slow end-to-end, fault and benchmark tests (make test + make test-slow = make test-all)
test-slow: | $(INSTALLED)
	$(VENV)/bin/python -m pytest -m 'slow and not peers'

## test-all : every test of the default install, the slow end-to-end, fault and benchmark ones included
test-all: | $(INSTALLED)
	$(VENV)/bin/python -m pytest -m 'not peers'

## test-peers: install the peers extra, then test `irl peers` (GAIL and AIRL on a tiny budget)
test-peers: $(PEERS_INSTALLED)
	$(VENV)/bin/python -m pytest -m peers

## bench    : benchmarks on RUN (needs its features stage) -> runs/bench.json
bench: $(FEATURES)
	$(IRL) bench --run-dir $(RUN) --out runs/bench.json

## generated: rewrite the generated files: mk/stages.mk (stage rules) and docs/configuration.md
generated: | $(INSTALLED)
	$(VENV)/bin/python -m irl.generated

## lint     : ruff (lint and format) and mypy
lint: | $(INSTALLED)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy
