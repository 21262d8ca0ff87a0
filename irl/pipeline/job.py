"""What a stage function is given: the run, whether to redo finished work, where to log, and for a
per-method stage the method and the digests of the inputs its stamp was taken from."""

from dataclasses import dataclass

from irl.config import Config
from irl.pipeline.freshness import Digests, Log
from irl.pipeline.rundir import RunPaths


@dataclass(frozen=True)
class StageJob:
    config: Config
    paths: RunPaths
    force: bool
    log: Log
    inputs: Digests
    method: str | None = None
