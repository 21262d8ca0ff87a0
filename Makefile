# Apprenticeship-learning pipeline. Every stage is a real file target whose prerequisites are the
# upstream artifact and the stage's own parameter file (runs/<name>/params/<stage>.toml), which
# `irl configure` rewrites only when that stage's config sections change. Make decides by mtime when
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
PARAMS := $(P)/expert.toml $(P)/task-only.toml $(P)/demos.toml $(P)/features.toml $(P)/bc.toml $(P)/learn.toml $(P)/evaluate.toml $(P)/transfer.toml $(P)/report.toml
EXPERT := $(RUN)/expert/metrics.json
TASK_ONLY := $(RUN)/task_only/metrics.json
DEMOS := $(RUN)/demos.npz
FEATURES := $(RUN)/expert_features.json
BC := $(RUN)/bc/metrics.json
LEARNED := $(RUN)/irl/summary.json
EVALUATION := $(RUN)/evaluation.json
REPORT := $(RUN)/report/index.html
TRANSFER := $(RUN)/transfer/results.json

.PHONY: help install run expert task-only demos features bc irl evaluate report transfer status sweep test test-all lint bench

## help     : list the targets
help:
	@grep -E '^## ' $(MAKEFILE_LIST) | sed 's/^## /  make /'
	@echo "  variables: CONFIG=$(CONFIG) RUN=$(RUN)"

## install  : create $(VENV) and install the project, Ray for sweeps and the dev tools (done on demand)
install: $(INSTALLED)
$(INSTALLED): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --upgrade pip
	$(VENV)/bin/pip install --quiet -e '.[dev,sweep]'
	touch $@

$(PARAMS) &: $(CONFIG) | $(INSTALLED)
	@$(IRL) configure --config $(CONFIG) --run-dir $(RUN)

## run      : the whole pipeline on CONFIG into RUN, rebuilding only what is stale (one process)
run: $(PARAMS)
	$(IRL) pipeline --run-dir $(RUN)

## expert   : train (or script) the expert -> RUN/expert/
expert: $(EXPERT)
$(EXPERT): $(P)/expert.toml
	$(IRL) expert --run-dir $(RUN)

## task-only: style runs: the agent trained on the task reward alone -> RUN/task_only/
task-only: $(TASK_ONLY)
$(TASK_ONLY): $(P)/task-only.toml
	$(IRL) task-only --run-dir $(RUN)

## demos    : roll the expert out -> RUN/demos.npz
demos: $(DEMOS)
$(DEMOS): $(P)/demos.toml $(EXPERT)
	$(IRL) demos --run-dir $(RUN)

## features : expert feature expectations -> RUN/expert_features.json
features: $(FEATURES)
$(FEATURES): $(P)/features.toml $(DEMOS)
	$(IRL) features --run-dir $(RUN)

## bc       : the behaviour-cloning baseline on the demonstrations -> RUN/bc/
bc: $(BC)
$(BC): $(P)/bc.toml $(DEMOS)
	$(IRL) bc --run-dir $(RUN)

## irl      : every IRL loop of [irl] methods (resumable) -> RUN/irl/<method>/
irl: $(LEARNED)
$(LEARNED): $(P)/learn.toml $(FEATURES)
	$(IRL) learn --run-dir $(RUN)

## evaluate : score every policy on the true task -> RUN/evaluation.json
evaluate: $(EVALUATION)
$(EVALUATION): $(P)/evaluate.toml $(EXPERT) $(TASK_ONLY) $(BC) $(LEARNED)
	$(IRL) evaluate --run-dir $(RUN)

## report   : tables and figures -> RUN/report/index.html
report: $(REPORT)
$(REPORT): $(P)/report.toml $(EVALUATION)
	$(IRL) report --run-dir $(RUN)

## transfer : not in run (minutes): fresh agents on each method's reward in [transfer] envs, then the report
transfer: $(TRANSFER) $(EVALUATION) $(P)/report.toml
	$(IRL) report --run-dir $(RUN)
$(TRANSFER): $(P)/transfer.toml $(LEARNED)
	$(IRL) transfer --run-dir $(RUN)

## status   : which stages of RUN are up to date
status: | $(INSTALLED)
	@$(IRL) status --run-dir $(RUN)

## sweep    : one pipeline per seed of SEEDS as Ray tasks -> RUN/seeds/<seed>/, RUN/sweep/
SEEDS ?= 0-4
sweep: | $(INSTALLED)
	$(IRL) sweep --config $(CONFIG) --run-dir $(RUN) --seeds $(SEEDS)

## test     : the fast suite: unit tests and one smoke pipeline (under 3 minutes on 2 cores)
test: | $(INSTALLED)
	$(VENV)/bin/python -m pytest

## test-all : every test, the slow end-to-end, fault and benchmark ones included (CI runs both)
test-all: | $(INSTALLED)
	$(VENV)/bin/python -m pytest -m ''

## bench    : benchmarks on RUN (needs its features stage) -> runs/bench.json
bench: $(FEATURES)
	$(IRL) bench --run-dir $(RUN) --out runs/bench.json

## lint     : ruff (lint and format) and mypy
lint: | $(INSTALLED)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy
