"""Running stages by the registry: record the config, check what a stage needs, skip it while its stamp
holds, run it, stamp it. ``irl pipeline``, every stage subcommand, the sweep's tasks and the benchmark
all come through here, so every stage skips, stamps and names a missing prerequisite the same way."""

from pathlib import Path

from common.errors import UserError
from common.files import copy_file, write_if_changed, write_json
from irl.config import Config, load_config
from irl.pipeline.freshness import Log, StageStamp, read_record
from irl.pipeline.job import StageJob
from irl.pipeline.rundir import RunPaths
from irl.pipeline.wiring import stage_learner
from irl.stages import BY_NAME, PIPELINE, STAGES, Stage, stage_files


def load_run(run_dir: Path, config_path: Path | None, overrides: list[str]) -> tuple[Config, RunPaths]:
    """The run's config (``config_path``, or else the run's stored ``config.toml``), recording nothing."""
    paths = RunPaths(run_dir)
    if run_dir.exists() and not run_dir.is_dir():
        raise UserError(f"run directory {run_dir} is a file; choose another --run-dir")
    if config_path is None:
        if not paths.config.is_file():
            raise UserError(f"{run_dir} has no config.toml yet; pass --config CONFIG to start this run")
        config_path = paths.config
    return load_config(config_path, overrides), paths


def prepare_run(run_dir: Path, config_path: Path | None, overrides: list[str]) -> tuple[Config, RunPaths]:
    """Resolve the run's config and record it: ``config.toml`` plus one parameter file per stage.

    Files are rewritten only when their content changes, so their mtimes say when a stage's inputs
    last changed (what make goes by). The caller holds the run folder's lock.
    """
    config, paths = load_run(run_dir, config_path, overrides)
    write_if_changed(paths.config, config.to_toml())
    for stage in STAGES:
        write_if_changed(paths.params(stage.name), stage.parameters(config))
    return config, paths


def _methods(stage: Stage, config: Config, methods: list[str] | None) -> list[str | None]:
    """The methods a stage keeps a stamp for: each asked for (default every one of [irl] methods) for a
    per-method stage, else the stage itself (None)."""
    return list(methods or config.irl.methods) if stage.per_method else [None]


def _stamp(stage: Stage, config: Config, paths: RunPaths, method: str | None) -> StageStamp:
    """The stamp of ``stage`` (of one of its methods), its input digests taken now."""
    name = stage.name if method is None else f"{stage.name} {method}"
    return StageStamp(name, stage_files(stage, config, paths, method), paths)


def needed(stage: Stage) -> list[Stage]:
    """Every stage ``stage`` depends on, directly or not, in pipeline order."""
    names = set(stage.needs)
    for name in stage.needs:
        names |= {s.name for s in needed(BY_NAME[name])}
    return [s for s in STAGES if s.name in names]


def check_needs(stage: Stage, config: Config, paths: RunPaths) -> None:
    """A one-line error naming the first earlier stage whose output is missing (existence only: no
    digest is taken)."""
    for earlier in needed(stage):
        for method in _methods(earlier, config, None):
            outputs = stage_files(earlier, config, paths, method).outputs
            missing = next((p for p in outputs if not p.exists()), None)
            if missing is not None:
                command = earlier.name if method is None else f"{earlier.name} --method {method}"
                raise UserError(f"{missing} does not exist; run `irl {command}` first")


def run_stage(
    name: str, config: Config, paths: RunPaths, force: bool, log: Log, methods: list[str] | None = None
) -> None:
    """Run one stage (one per-method stamp at a time), skipping what its stamps say is up to date.

    The stamps are checked before the stage's module is imported, so a stage with nothing to do answers
    at once; each is made again right before its work, so its recorded cost is its own.
    """
    stage = BY_NAME[name]
    check_needs(stage, config, paths)
    if stage.per_method and not config.irl.methods:
        log(f"{name}: no IRL method in [irl] methods (the baselines alone); nothing to do")
        return
    stale: list[str | None] = []
    for method in _methods(stage, config, methods):
        stamp = _stamp(stage, config, paths, method)
        if not force and stamp.state() == "up to date":
            stamp.say_up_to_date(log)
        else:
            stale.append(method)
    if not stale:
        return
    processes = min(config.compute.method_processes, len(stale))
    if stage.load_side_by_side is not None and processes > 1:
        stamps = [_stamp(stage, config, paths, m) for m in stale]
        jobs = [StageJob(config, paths, force, log, s.inputs, m) for m, s in zip(stale, stamps, strict=True)]
        steps = stage.load_side_by_side()(jobs, processes)
        for stamp, method in zip(stamps, stale, strict=True):
            stamp.record(env_steps=steps[str(method)], learner=stage_learner(name, config))
        return
    function = stage.load()
    for method in stale:
        stamp = _stamp(stage, config, paths, method)
        function(StageJob(config, paths, force, log, stamp.inputs, method))
        stamp.record(learner=stage_learner(name, config))


def adopt_stage(name: str, config: Config, paths: RunPaths, source: RunPaths, log: Log) -> bool:
    """Take a stage's outputs and stamp from another run folder where that stamp is up to date and was
    made from exactly this run's inputs (a sweep's grid cells share one expert per seed); True if taken.

    The copies are checked like any stamp afterwards, so a torn copy or a changed source leaves the
    stage stale and it runs here after all.
    """
    stage = BY_NAME[name]
    assert not stage.per_method, "a per-method stage is never shared"
    mine, theirs = _stamp(stage, config, paths, None), _stamp(stage, config, source, None)
    if mine.state() == "up to date" or theirs.state() != "up to date" or theirs.inputs != mine.inputs:
        return False
    record = read_record(source.stamp(mine.stage))
    for output in stage_files(stage, config, paths).outputs:
        copy_file(source.root / output.relative_to(paths.root), output)
    write_json(paths.stamp(mine.stage), record)
    taken = _stamp(stage, config, paths, None).state() == "up to date"
    if taken:
        log(f"{stage.name}: taken from {source.root} (the same inputs)")
    return taken


def run_pipeline(config: Config, paths: RunPaths, force: bool, log: Log) -> None:
    """Every stage of the pipeline in order, on one pool of rollout workers; those up to date skip."""
    from irl.pipeline.wiring import one_rollout_pool

    with one_rollout_pool():
        for stage in PIPELINE:
            run_stage(stage.name, config, paths, force, log)


def stage_status(config: Config, paths: RunPaths, pipeline_only: bool = False) -> dict[str, str]:
    """Each stamp's state under the same rule the runner skips by (of the pipeline's stages only, or
    of every stage), for ``config`` as given: nothing is recorded here, so a stage whose parameter
    file ``config`` would rewrite, or one after it, is stale although its stamp still matches."""
    changed = {stage.name for stage in STAGES if _parameters_changed(stage, config, paths)}

    def state(stage: Stage, stamp: StageStamp) -> str:
        recorded = stamp.state()
        if recorded != "up to date":
            return recorded
        if stage.name in changed:
            return "stale (its parameters changed)"
        if changed & ({earlier.name for earlier in needed(stage)} | set(stage.reads_if_present)):
            return "stale (an earlier stage's parameters changed)"
        return recorded

    stages = PIPELINE if pipeline_only else STAGES
    return {
        stamp.stage: state(stage, stamp)
        for stage in stages
        for stamp in [_stamp(stage, config, paths, m) for m in _methods(stage, config, None)]
    }


def _parameters_changed(stage: Stage, config: Config, paths: RunPaths) -> bool:
    """Whether recording ``config`` would rewrite the stage's parameter file (read, not written)."""
    recorded = paths.params(stage.name)
    return recorded.is_file() and recorded.read_text(encoding="utf-8") != stage.parameters(config)
