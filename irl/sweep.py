"""``irl sweep``: one full pipeline per seed on Ray, then statistics over the seeds.

Each seed is an ordinary run folder, ``runs/<name>/seeds/<seed>/``, made by the same stage functions as
``irl pipeline`` with ``run.seed`` set, so its numbers equal a single run with that seed. A seed runs as
a few dependent Ray tasks (see :func:`irl.stages.sweep_parts`), each on one CPU. A seed whose
stages are all up to date is not submitted again; a seed that fails is reported with its one-line error
and does not stop the others. Ray is imported here and nowhere else in the product.
"""

import os
import re
import socket
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from common.errors import UserError, first_line
from common.files import read_json, write_json
from common.lock import folder_lock
from irl.config import load_config
from irl.grid import Cell, cell_dir, check_cells, grid_cells
from irl.maths.stats import describe_over_seeds
from irl.pipeline.freshness import Log
from irl.pipeline.records import (
    load_evaluation,
    load_expert_metrics,
    load_peer_results,
    load_transfer_results,
)
from irl.pipeline.rundir import SCRATCH, RunPaths, transfer_agent_name
from irl.pipeline.schemas import Scores, TransferResults
from irl.runner import adopt_stage, load_run, prepare_run, run_stage, stage_status
from irl.stages import STAGES, sweep_parts

#: What the task of one seed records in its run folder when it ends.
SEED_RESULT = "sweep_seed.json"
#: Stages that the cells of a grid share within a seed (where their inputs are the same): one expert and
#: one task-only agent per seed, so a curve over cells compares the same expert's demonstrations.
CELL_SHARED_STAGES = ("expert", "task-only")
CONNECT_TIMEOUT_S = 5.0
#: One seed of one cell (the cell without a name when there is no grid).
Job = tuple[Cell, int]
#: The policies compared over seeds (an apprentice only as its method's closest or in its mixture).
SWEPT_KINDS = ("expert", "random", "task-only", "bc", "replay", "mixture", "closest")


def parse_seeds(text: str) -> list[int]:
    """``"0-4"`` -> [0, 1, 2, 3, 4]; ``"0,3,7"``, ``"0-2,5"`` and ``"3"`` work too; no seed is an error."""
    seeds: list[int] = []
    for part in text.split(","):
        match = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", part)
        if match is None:
            raise UserError(f"--seeds {text!r}: {part!r} is not a seed or a range like 0-4")
        low, high = int(match.group(1)), int(match.group(2) or match.group(1))
        seeds += [s for s in range(low, high + 1) if s not in seeds]
    if not seeds:
        raise UserError(f"--seeds {text!r} names no seed; give a range like 0-4 with low <= high")
    return seeds


def seed_overrides(overrides: Sequence[str], seed: int, extras: Sequence[str] = ()) -> list[str]:
    """The seed's config: the sweep's, with its own root seed and one rollout worker per task; with
    ``extras`` (``transfer``, ``peers``) their agents' root seed too, so each seed's agents learn from
    seeds of their own."""
    return [
        *overrides,
        f"run.seed={seed}",
        "compute.workers=1",
        *(f"{extra}.seed={seed}" for extra in extras),
    ]


def seed_dir(run_dir: Path, seed: int) -> Path:
    return run_dir / "seeds" / str(seed)


def run_seed_part(
    config_path: str,
    run_dir: str,
    overrides: list[str],
    stages: list[str],
    share_from: str | None,
    *before: dict[str, Any],
    source_prepared: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Some stages of one seed's pipeline (a Ray task), once the parts it depends on (``before``) are done.

    ``stages`` are names of :data:`irl.stages.STAGES`, or ``learn:<method>`` for one method's loop. The
    task holds the seed folder's lock while it works: exclusively, or shared for a per-method part, so
    the methods of one seed run side by side and nothing else writes there meanwhile. With
    ``share_from`` (the same seed's folder in the grid's first cell, whose first part's result is
    ``source_prepared`` when this sweep runs it: waited for, not inherited) the stages of
    :data:`CELL_SHARED_STAGES` are taken from there where their inputs are the same. A failed part
    passes its error on, so the seed reports the first problem it met, on one line. Progress goes to
    ``pipeline.log`` in the seed's folder, not to the sweep's terminal.
    """
    failed = next((b for b in before if b["status"] != "done"), None)
    if failed is not None:
        return {**failed, "wall_s": 0.0}
    import torch

    torch.set_num_threads(1)
    folder, start = Path(run_dir), time.perf_counter()
    result: dict[str, Any] = {"status": "done", "error": None}
    per_method = all(":" in stage for stage in stages)
    try:
        with folder_lock(folder, f"irl sweep task {' '.join(stages)}", shared=per_method):
            config, paths = (load_run if per_method else prepare_run)(folder, Path(config_path), overrides)
            with open(folder / "pipeline.log", "a", encoding="utf-8") as handle:
                log = lambda line: print(line, file=handle, flush=True)  # noqa: E731
                if share_from is not None:
                    for name in [n for n in CELL_SHARED_STAGES if n in stages]:  # in pipeline order
                        adopt_stage(name, config, paths, RunPaths(Path(share_from)), log)
                for stage in stages:
                    name, _, method = stage.partition(":")
                    run_stage(name, config, paths, False, log, [method] if method else None)
    except UserError as exc:
        result = {"status": "failed", "error": str(exc)}
    except Exception as exc:  # noqa: BLE001  (one seed's crash is reported, the others go on)
        result = {"status": "failed", "error": f"internal error: {type(exc).__name__}: {exc}"}
    result["wall_s"] = round(time.perf_counter() - start, 3)
    return result


def _is_finished(config_path: Path, run_dir: Path, overrides: list[str], extras: Sequence[str] = ()) -> bool:
    """Every pipeline stage of the seed (and those of ``extras``, outside the pipeline) is up to date and
    its last task succeeded (read, not written)."""
    record = run_dir / SEED_RESULT
    if not record.is_file():
        return False
    try:
        config, paths = load_run(run_dir, config_path, overrides)
        done = read_json(record, "seed result", "sweep").get("status") == "done"
    except UserError:
        return False  # the task will meet the same problem and report it
    states = stage_status(config, paths, pipeline_only=not extras)
    outside = {stage.name for stage in STAGES if not stage.in_pipeline}  # run only when asked for
    kept = {name: state for name, state in states.items() if name not in outside or name in extras}
    return done and all(state == "up to date" for state in kept.values())


def _check_reachable(address: str) -> None:
    """Fail within a few seconds, with one line, when nothing listens at ``host:port``."""
    if address == "auto":
        return
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        raise UserError(f"--address {address!r} must look like host:port (or ray://host:port, or auto)")
    try:
        socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise UserError(
            f"no Ray cluster answers at {address} ({exc.strerror or exc}) within {CONNECT_TIMEOUT_S:g} s; "
            "start one with `ray start --head` or leave out --address for a local one"
        ) from None


@contextmanager
def ray_cluster(address: str | None, num_cpus: int | None = None) -> Iterator[Any]:
    """Join the cluster at ``address`` (or ``RAY_ADDRESS``), or start a local one on this machine's
    cores without a dashboard; shut the connection (and a local cluster) down afterwards."""
    try:
        import ray
    except ImportError:
        raise UserError("Ray is not installed; run `make sweep` or `pip install -e '.[sweep]'`") from None
    address = address or os.environ.get("RAY_ADDRESS") or None
    if address is not None:
        _check_reachable(address)
    options: dict[str, Any] = {"log_to_driver": False, "configure_logging": False}
    try:
        if address is None:
            ray.init(num_cpus=num_cpus or os.cpu_count(), include_dashboard=False, **options)
        else:
            ray.init(address=address, **options)
    except (OSError, ray.exceptions.RayError) as exc:  # OSError: ConnectionError too
        if address is not None:
            raise UserError(f"cannot join the Ray cluster at {address}: {first_line(exc)}") from None
        # met on a loaded machine: the new cluster's GCS server did not answer in time
        raise UserError(
            f"could not start a local Ray cluster ({first_line(exc)}); run the sweep again, or start one "
            "with `ray start --head` and pass its address with --address"
        ) from None
    try:
        yield ray
    finally:
        ray.shutdown()


def run_sweep(
    config_path: Path,
    run_dir: Path,
    seeds: list[int],
    *,
    address: str | None,
    overrides: Sequence[str],
    log: Log,
    grid: dict[str, list[str]] | None = None,
    task: Callable[..., dict[str, Any]] = run_seed_part,
    num_cpus: int | None = None,
    transfer: bool = False,
    peers: bool = False,
) -> dict[str, Any]:
    """Run the pipeline of every unfinished seed (of every cell of ``grid``) on Ray, then write the
    sweep's summary and report. With ``transfer`` each seed also runs ``irl transfer`` (its agents' root
    seed the seed's own) and the summary holds its agents over seeds; with ``peers`` ``irl peers`` the
    same way, its methods (at their last budget) among the seed's policies.

    ``task`` is the function each Ray task runs (:func:`run_seed_part`; tests wrap it to stop at a
    known point); ``num_cpus`` sizes a local cluster (default: the machine's cores).
    """
    cells = grid_cells(grid or {})
    check_cells(config_path, overrides, cells)  # a config error: once, before any task
    methods = load_config(config_path, list(overrides)).irl.methods
    # peers first: AIRL's reward, once made, is one more of the transfer stage's rewards
    extras = [name for name, wanted in (("peers", peers), ("transfer", transfer)) if wanted]
    jobs = {
        (cell, s): seed_overrides([*overrides, *cell.overrides], s, extras) for cell in cells for s in seeds
    }
    folder = {(cell, s): seed_dir(cell_dir(run_dir, cell), s) for cell, s in jobs}
    pending = [
        job for job, extra in jobs.items() if not _is_finished(config_path, folder[job], extra, extras)
    ]
    for cell, seed in [job for job in jobs if job not in pending]:
        log(f"sweep: {_label(cell, seed)} is up to date")
    results: dict[Job, dict[str, Any]] = {}
    if pending:
        start = time.perf_counter()
        with ray_cluster(address, num_cpus) as ray:
            part = ray.remote(num_cpus=1, max_retries=0)(task)
            parts = sweep_parts(list(methods), extras)
            waiting = _submit(part, str(config_path.resolve()), parts, cells, jobs, folder, pending)
            log(f"sweep: {len(pending)} seed(s) submitted to Ray ({ray.cluster_resources().get('CPU')} CPUs)")
            results = _collect(ray, waiting, folder, log)
        log(f"sweep: {len(pending)} seed(s) ran in {time.perf_counter() - start:.0f} s")
    summaries = {
        cell.name: summarise_seeds(
            {s: folder[cell, s] for s in seeds}, {s: r for (c, s), r in results.items() if c == cell}
        )
        for cell in cells
    }
    summary = summaries[""] if not grid else grid_summary(grid, cells, summaries)
    write_json(run_dir / "sweep" / "summary.json", summary)
    from irl.report.sweep_report import write_sweep_report

    write_sweep_report(summary, run_dir / "sweep" / "report")
    finished = sum(cell_summary["finished"] for cell_summary in summaries.values())
    log(f"sweep: {finished} of {len(jobs)} seed(s) finished -> {run_dir / 'sweep'}")
    return summary


def _submit(
    part: Any,
    config_file: str,
    parts: list[list[str]],
    cells: list[Cell],
    jobs: dict[Job, list[str]],
    folder: dict[Job, Path],
    pending: list[Job],
) -> dict[Any, tuple[Job, list[Any]]]:
    """Each pending seed's Ray tasks (:func:`irl.stages.sweep_parts`): its last task's ref, with the job and
    the refs of its earlier tasks. A cell other than the first takes that cell's expert, once it is made.
    Paths are absolute: a worker's working directory need not be the driver's."""
    first, learns, last = parts
    waiting: dict[Any, tuple[Job, list[Any]]] = {}
    prepared: dict[Job, Any] = {}
    for cell, s in pending:  # the grid's first cell first
        source = (cells[0], s)
        share = None if cell == cells[0] else str(folder[source].resolve())
        args = (config_file, str(folder[cell, s].resolve()), jobs[cell, s])
        waited = {"source_prepared": prepared[source]} if share and source in prepared else {}
        prepared[cell, s] = prep = part.remote(*args, first, share, **waited)
        learned = [part.remote(*args, [stage], None, prep) for stage in learns]
        waiting[part.remote(*args, last, None, prep, *learned)] = ((cell, s), [prep, *learned])
    return waiting


def ray_failure(exc: BaseException) -> str:
    """One line for a seed whose task Ray could not finish (its worker died, or a part it waited on):
    Ray's own message opens with the task's name and pid and ends with the cause, so the cause is kept."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    cause = lines[-1] if lines else first_line(exc)
    return f"{cause} (rerun the same sweep: finished stages are kept)"


def _collect(
    ray: Any, waiting: dict[Any, tuple[Job, list[Any]]], folder: dict[Job, Path], log: Log
) -> dict[Job, dict[str, Any]]:
    """Each seed's result as its last task ends, recorded in its folder; a dead worker fails its seed only."""
    results: dict[Job, dict[str, Any]] = {}
    while waiting:
        [ready], _ = ray.wait(list(waiting), num_returns=1)
        job, earlier = waiting.pop(ready)
        try:
            result = ray.get(ready)
            result["wall_s"] = round(sum(r["wall_s"] for r in ray.get(earlier)) + result["wall_s"], 3)
        except ray.exceptions.RayError as exc:
            result = {"status": "failed", "error": ray_failure(exc), "wall_s": 0.0}
        results[job] = result
        if folder[job].is_dir():
            write_json(folder[job] / SEED_RESULT, result)
        outcome = "done" if result["status"] == "done" else f"failed: {result['error']}"
        log(f"sweep: {_label(*job)} {outcome} ({result['wall_s']:.0f} s of work)")
    return results


def _label(cell: Cell, seed: int) -> str:
    return f"seed {seed}" + (f" of {cell.name}" if cell.name else "")


def grid_summary(
    grid: dict[str, list[str]], cells: list[Cell], summaries: dict[str, dict[str, Any]]
) -> dict[str, Any]:
    """``summary.json`` of a grid: its axes, and each cell's values and summary over seeds."""
    return {
        "grid": grid,
        "seeds": next(iter(summaries.values()))["seeds"],
        "cells": {
            cell.name: {"values": {key: cell.value(key) for key in grid}, **summaries[cell.name]}
            for cell in cells
        },
    }


def _seed_record(folder: Path, result: dict[str, Any] | None) -> dict[str, Any]:
    """What one seed produced: its task's result and, when it finished, the numbers of its run."""
    if result is None:  # not run by this sweep: it was up to date
        result = read_json(folder / SEED_RESULT, "seed result", "sweep")
    record: dict[str, Any] = {**result}
    if result["status"] != "done":
        return record
    paths = RunPaths(folder)
    evaluation = load_evaluation(paths.evaluation)
    expert = load_expert_metrics(paths)
    no_irl = not load_config(paths.config, []).irl.methods  # the baselines alone: no learn stage ran
    summary = {} if no_irl else read_json(paths.irl_summary, "IRL summary", "learn")
    record["policies"] = {
        who: scores
        for name, entry in evaluation.policies.items()
        if entry.kind in SWEPT_KINDS
        for who, scores in scores_by_goals(name, entry).items()
    }
    record["methods"] = {
        m: {
            "apprentices": s["apprentices"],
            "converged": s["stop_reason"] == "converged",
            "apprentice_env_steps": s["apprentice_env_steps"],
            # the RL step under its own w (absent from summaries written before it was recorded)
            **{k: s[k] for k in ("largest_shortfall", "short_of_their_w") if s.get(k) is not None},
        }
        for m, s in summary.items()
    }
    record["env_steps"] = expert.timesteps + sum(s["apprentice_env_steps"] for s in summary.values())
    record["noise_floor"] = float(
        read_json(paths.expert_features, "expert features", "features")["noise_floor"]
    )
    transfer = load_transfer_results(paths)
    if transfer is not None:
        record["transfer"] = _transfer_scores(transfer)
    peers = load_peer_results(paths)
    if peers is not None:  # each adversarial learner as it ended (its last budget), beside BC and the IRL
        last = {agent.method: agent for agent in sorted(peers.agents, key=lambda a: a.budget or 0)}
        for method, entry in last.items():
            record["policies"] |= scores_by_goals(method, entry)
    return record


def _transfer_scores(results: TransferResults) -> dict[str, dict[str, float]]:
    """A seed's transfer agents, and its policies as they are under drawn starts, by "<who> in <env>"."""
    scored = {f"{transfer_agent_name(a.method, a.start or SCRATCH)} in {a.env_id}": a for a in results.agents}
    for env, policies in results.as_they_are.items():
        scored |= {f"{name} (as it is) in {env}": entry for name, entry in policies.items()}
    return {
        named: scores
        for who, entry in scored.items()
        for named, scores in scores_by_goals(who, entry).items()
    }


def scores_by_goals(name: str, entry: Scores) -> dict[str, dict[str, float]]:
    """One scored policy's numbers compared over seeds (success; normalised return and the style's violation
    rate where scored) and, under a ``[demos] goal_region``, the same as ``"<name> (seen goals)"`` and
    ``"<name> (unseen goals)"``: the goal shift is read over seeds on the goals no demonstration showed."""

    def scores(scored: Scores) -> dict[str, float]:
        compared = {
            "success_rate": scored.success_rate,
            "normalised_mean_return": scored.normalised_mean_return,
            "violation_rate": scored.violation_rate,
            "reached_and_kept_rate": scored.reached_and_kept_rate,
        }
        return {metric: value for metric, value in compared.items() if value is not None}

    parts = entry.goals
    return {name: scores(entry), **{f"{name} ({part} goals)": scores(parts[part]) for part in parts}}


#: What is compared over seeds, per policy; the style's violation rate only in style runs (else None).
SEED_METRICS = ("success_rate", "normalised_mean_return", "violation_rate", "reached_and_kept_rate")


def summarise_seeds(folders: dict[int, Path], results: dict[int, dict[str, Any]]) -> dict[str, Any]:
    """``summary.json``: per seed what it produced; per policy and method, mean and IQM over the
    finished seeds, each with a 95% percentile-bootstrap interval."""
    records = {s: _seed_record(folder, results.get(s)) for s, folder in folders.items()}
    done = {s: r for s, r in records.items() if r["status"] == "done"}
    rng = np.random.default_rng(0)  # the intervals are reproducible too

    def over(values: list[float]) -> dict[str, Any] | None:
        return describe_over_seeds(values, rng) if values else None

    names = sorted({p for r in done.values() for p in r["policies"]}, key=_policy_order)
    methods = sorted({m for r in done.values() for m in r["methods"]})

    return {
        "seeds": list(folders),
        "finished": len(done),
        "failed": {str(s): r["error"] for s, r in records.items() if r["status"] != "done"},
        "policies": {
            name: {
                metric: over(
                    [p[name][metric] for r in done.values() if metric in (p := r["policies"]).get(name, {})]
                )
                for metric in SEED_METRICS
            }
            for name in names
        },
        "methods": {m: _method_over_seeds([r["methods"][m] for r in done.values()], over) for m in methods},
        "env_steps": over([r["env_steps"] for r in done.values()]),
        "noise_floor": over([r["noise_floor"] for r in done.values()]),
        "transfer": {
            who: {
                metric: over(
                    [
                        r["transfer"][who][metric]
                        for r in done.values()
                        if metric in r.get("transfer", {}).get(who, {})
                    ]
                )
                for metric in ("success_rate", "violation_rate", "reached_and_kept_rate")
            }
            for who in sorted({w for r in done.values() for w in r.get("transfer", {})})
        },
        "wall_s": over([r["wall_s"] for r in done.values()]),
        "per_seed": {str(s): r for s, r in records.items()},
    }


def _method_over_seeds(
    seeds: list[dict[str, Any]], over: Callable[[list[float]], dict[str, Any] | None]
) -> dict[str, Any]:
    """One method's loop over the finished seeds: how many converged, its apprentices and their env
    steps, and (where recorded) its largest shortfall under its own w and how many fell short."""
    return {
        "converged_seeds": sum(s["converged"] for s in seeds),
        "apprentices": over([s["apprentices"] for s in seeds]),
        "apprentice_env_steps": over([s["apprentice_env_steps"] for s in seeds]),
        **{
            key: over([s[key] for s in seeds if key in s])
            for key in ("largest_shortfall", "short_of_their_w")
        },
    }


def _policy_order(name: str) -> tuple[int, str]:
    base = name.split(" (", 1)[0]  # "bc (unseen goals)" stays beside "bc"
    return ({"expert": 0, "random": 1, "task-only": 2, "bc": 3, "replay": 4}.get(base, 5), name)
