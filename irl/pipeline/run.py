"""The stages in pipeline order, each imported only when it runs, so a config mistake answers at once."""

import importlib
from typing import Any

from irl.config import Config
from irl.pipeline.freshness import Log, StageStamp
from irl.pipeline.rundir import RunPaths

#: Each stage's module and function, in pipeline order.
STAGES: dict[str, tuple[str, str]] = {
    "expert": ("irl.pipeline.expert", "run_expert"),
    "task-only": ("irl.pipeline.task_only", "run_task_only"),
    "demos": ("irl.pipeline.demos", "run_demos"),
    "features": ("irl.pipeline.features", "run_features"),
    "bc": ("irl.pipeline.bc", "run_bc"),
    "learn": ("irl.pipeline.learn", "run_learn_stage"),
    "evaluate": ("irl.pipeline.evaluate", "run_evaluate"),
    "report": ("irl.report.stage", "run_report"),
}

#: Stages outside the pipeline (minutes of training each): run on their own, before the report that
#: shows them.
EXTRA_STAGES: dict[str, tuple[str, str]] = {"transfer": ("irl.pipeline.transfer", "run_transfer")}


def run_stage(stage: str, config: Config, paths: RunPaths, force: bool, log: Log, **options: Any) -> None:
    """Run one stage (skipped by its own freshness rule unless ``force``).

    The rule is first applied here, so a stage with nothing to do answers before its module (torch, the
    simulator, a solver) is imported; the stage applies it again itself.
    """
    methods = options.get("methods") or config.irl.methods
    names = [f"learn {m}" for m in methods] if stage == "learn" else [stage]
    stamps = [StageStamp(name, config, paths) for name in names]
    if not force and all(stamp.state() == "up to date" for stamp in stamps):
        for stamp in stamps:
            stamp.say_up_to_date(log)
        return
    module, function = {**STAGES, **EXTRA_STAGES}[stage]
    getattr(importlib.import_module(module), function)(config, paths, force, log, **options)


def run_pipeline(config: Config, paths: RunPaths, force: bool, log: Log) -> None:
    """Every stage in order, on one pool of rollout workers; those already up to date are skipped."""
    from irl.pipeline.wiring import one_rollout_pool

    with one_rollout_pool():
        for stage in STAGES:
            run_stage(stage, config, paths, force, log)
