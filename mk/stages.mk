# Generated from irl/stages.py by `make generated`; do not edit (tests/test_stages.py checks it).

PARAMS := $(P)/expert.toml $(P)/task-only.toml $(P)/demos.toml $(P)/features.toml $(P)/bc.toml $(P)/learn.toml $(P)/evaluate.toml $(P)/transfer.toml $(P)/peers.toml $(P)/report.toml
EXPERT := $(RUN)/expert/metrics.json
TASK_ONLY := $(RUN)/task_only/metrics.json
DEMOS := $(RUN)/demos.npz
FEATURES := $(RUN)/expert_features.json
BC := $(RUN)/bc/metrics.json
LEARN := $(RUN)/irl/summary.json
EVALUATE := $(RUN)/evaluation.json
TRANSFER := $(RUN)/transfer/results.json
PEERS := $(RUN)/peers/results.json
REPORT := $(RUN)/report/index.html
STAGE_TARGETS := expert task-only demos features bc learn evaluate transfer peers report

## expert   : train (or script) the expert and score it; with [demos] source, import and score that dataset
expert: $(EXPERT)
$(EXPERT): $(P)/expert.toml
	$(IRL) expert --run-dir $(RUN)

## task-only: style runs: train the task-only reference agent on the true task reward
task-only: $(TASK_ONLY)
$(TASK_ONLY): $(P)/task-only.toml
	$(IRL) task-only --run-dir $(RUN)

## demos    : roll the expert out into demos.npz
demos: $(DEMOS)
$(DEMOS): $(P)/demos.toml $(EXPERT)
	$(IRL) demos --run-dir $(RUN)

## features : compute mu_E into expert_features.json
features: $(FEATURES)
$(FEATURES): $(P)/features.toml $(DEMOS)
	$(IRL) features --run-dir $(RUN)

## bc       : fit the behaviour-cloning baseline on the demonstrations
bc: $(BC)
$(BC): $(P)/bc.toml $(DEMOS)
	$(IRL) bc --run-dir $(RUN)

## learn    : run the IRL loop of each method (resumable)
learn: $(LEARN)
$(LEARN): $(P)/learn.toml $(FEATURES)
	$(IRL) learn --run-dir $(RUN)

## evaluate : score every policy on the true task
evaluate: $(EVALUATE)
$(EVALUATE): $(P)/evaluate.toml $(EXPERT) $(TASK_ONLY) $(BC) $(FEATURES) $(LEARN)
	$(IRL) evaluate --run-dir $(RUN)

## transfer : train fresh agents on each method's reward and the true one, in [transfer] envs; not in run (minutes), redraws report
transfer: $(TRANSFER) $(P)/report.toml $(EVALUATE) $(LEARN)
	$(IRL) report --run-dir $(RUN)
$(TRANSFER): $(P)/transfer.toml $(EXPERT) $(TASK_ONLY) $(BC) $(FEATURES) $(LEARN)
	$(IRL) transfer --run-dir $(RUN)

## peers    : train GAIL and AIRL (imitation, an optional extra) on the demonstrations and score them; not in run (minutes), redraws report
peers: $(PEERS) $(P)/report.toml $(EVALUATE) $(LEARN)
	$(IRL) report --run-dir $(RUN)
$(PEERS): $(P)/peers.toml $(DEMOS) $(FEATURES)
	$(IRL) peers --run-dir $(RUN)

## report   : write report/index.html, report.md and figures
report: $(REPORT)
$(REPORT): $(P)/report.toml $(EVALUATE) $(LEARN)
	$(IRL) report --run-dir $(RUN)
