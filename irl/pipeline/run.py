"""The stages in pipeline order, each imported only when it runs, so a config mistake answers at once."""

import importlib
from typing import Any

from irl.config import Config
from irl.pipeline.freshness import Log
from irl.pipeline.rundir import RunPaths

#: Each stage's module and function, in pipeline order.
STAGES: dict[str, tuple[str, str]] = {
    "expert": ("irl.pipeline.expert", "run_expert"),
    "task-only": ("irl.pipeline.task_only", "run_task_only"),
    "demos": ("irl.pipeline.demos", "run_demos"),
    "features": ("irl.pipeline.features", "run_features"),
    "learn": ("irl.pipeline.learn", "run_learn_stage"),
    "evaluate": ("irl.pipeline.evaluate", "run_evaluate"),
    "report": ("irl.report.stage", "run_report"),
}


def run_stage(stage: str, config: Config, paths: RunPaths, force: bool, log: Log, **options: Any) -> None:
    """Run one stage (skipped by its own freshness rule unless ``force``)."""
    module, function = STAGES[stage]
    getattr(importlib.import_module(module), function)(config, paths, force, log, **options)


def run_pipeline(config: Config, paths: RunPaths, force: bool, log: Log) -> None:
    """Every stage in order; those already up to date are skipped."""
    for stage in STAGES:
        run_stage(stage, config, paths, force, log)
