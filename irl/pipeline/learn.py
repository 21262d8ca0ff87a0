"""The learn stage: one method's IRL loop on the Panda arm, resumable iteration by iteration.

:func:`irl.maths.loop.run_irl` owns the loop; :class:`~irl.pipeline.apprentice_steps.ApprenticeSteps`
gives it its two steps, :class:`~irl.pipeline.iteration_store.IterationStore` keeps the finished
iterations, and :class:`~irl.pipeline.shared_work.SharedWork` the work methods share. This module wires
them together and writes ``history.json`` and ``irl/summary.json``.
"""

import dataclasses
import multiprocessing
import shutil
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from typing import Any, cast

import numpy as np

from common.files import to_json, write_if_changed
from common.records import write_record
from experts.envs import env_steps
from irl.config import Config
from irl.maths.iteration import Iteration, mean_unit_weights
from irl.maths.loop import LoopResult, run_irl
from irl.maths.methods import UNIFORM_MIXTURE, Method
from irl.maths.mixture import fit_mixture
from irl.maths.shortfall import shortfall
from irl.maths.style import cosine_similarity, epic_distance, reference_states
from irl.pipeline.apprentice_steps import ApprenticeSteps
from irl.pipeline.history import iteration_to_json, load_history
from irl.pipeline.iteration_store import IterationStore
from irl.pipeline.job import StageJob
from irl.pipeline.records import load_expert_features
from irl.pipeline.rundir import RunPaths
from irl.pipeline.schemas import HistoryRecord, IterationRecord, MixtureRecord
from irl.pipeline.shared_work import SharedWork
from irl.pipeline.wiring import feature_map_of, true_weights


def run_learn(job: StageJob) -> None:
    """The IRL loop of ``job.method``, resumed where its inputs allow; then the summary, once every
    method of [irl] methods has a history."""
    config, paths, method = job.config, job.paths, cast(Method, job.method)
    expert = load_expert_features(config, paths)
    start = time.perf_counter()
    result = _run_loop(job, expert, config.irl.max_iterations)
    record = history_record(method, config, expert, result, time.perf_counter() - start)
    write_record(paths.history(method), record)
    caveat = f" (below the noise floor {record.noise_floor:.4f} of mu_E)"
    caveat = caveat if record.final_t_below_noise_floor else ""
    if record.stop_threshold > record.epsilon:
        caveat += f" (stopping at t <= {record.stop_threshold:.4f}, mu_E's noise, above epsilon)"
    outcome = f"{result.stop_reason} with t = {result.final_t:.4f}{caveat}"
    job.log(f"learn {method}: {outcome} -> {paths.history(method)}")
    write_irl_summary(config, paths)


def stop_threshold(config: Config, expert: dict[str, Any]) -> float:
    """The margin the loop stops at: epsilon, or the noise of mu_E along one direction where larger.

    A margin t is measured along a unit w, and mu_E's Monte-Carlo error along a direction is about
    ``noise_floor / sqrt(k)`` (the noise floor is ``||stderr(mu_E)||`` over k components), so a smaller
    t is noise the loop would chase. It grows as 1/sqrt(N) with N demonstrations: with the shipped
    configs it stays below epsilon at their N and takes over only for far fewer demonstrations.
    """
    k = len(expert["mu"])
    along_w = config.irl.noise_floor_factor * float(expert["noise_floor"]) / np.sqrt(k)
    return max(config.irl.epsilon, along_w)


def _run_loop(job: StageJob, expert: dict[str, Any], max_iterations: int) -> LoopResult:
    """Resume the loop of ``job.method`` and run it to ``max_iterations`` apprentices (or convergence),
    committing every iteration as it finishes."""
    config, paths, log = job.config, job.paths, job.log
    method = cast(Method, job.method)  # a name [irl] methods was checked against
    mu_expert = np.asarray(expert["mu"], dtype=np.float64)
    store = IterationStore(paths, method)
    steps = ApprenticeSteps(config, method, (mu_expert, np.asarray(expert["stderr"])), store, log)
    done = store.resume(job.inputs, job.force, steps.feature_map.dim, lambda m: log(f"learn {method}: {m}"))
    steps.shared = SharedWork(paths.root / "irl", job.inputs, job.force)
    steps.apprentice_mus = {it.index: (it.mu, it.mu_stderr) for it in done if it.index >= 1}
    if done:
        log(f"learn {method}: resuming after {len(done)} finished iteration(s)")

    def commit(iteration: Any) -> None:
        store.commit(iteration)
        if iteration.index >= 1:
            steps.apprentice_mus[iteration.index] = (iteration.mu, iteration.mu_stderr)
        distance = np.linalg.norm(mu_expert - iteration.mu)
        log(f"learn {method}: iteration {iteration.index} done, ||mu_E - mu|| = {distance:.4f}")

    with steps.runner:
        return run_irl(
            method=method,
            mu_expert=mu_expert,
            train_apprentice=steps.train_apprentice,
            estimate_mu=steps.estimate_mu,
            epsilon=stop_threshold(config, expert),
            max_iterations=max_iterations,
            done=done,
            on_iteration=commit,
            constant_mu=1.0 - config.features.gamma**config.run.horizon,
        )


#: The methods whose first w is mu_E - mu^(0), so their first apprentice is one training run.
FIRST_APPRENTICE_SHARED = ("max-margin", "projection")


def run_learn_side_by_side(jobs: list[StageJob], processes: int) -> dict[str, int]:
    """The loops of ``jobs`` (one method each) in ``processes`` spawned processes at once; the env steps
    each took. The work max-margin and projection share, mu^(0) and their common first apprentice, is
    done first, once, by the first of them in this process. Each loop then
    resumes from what is on disk exactly as a sequential run would reuse it, so the histories are
    those of a sequential run."""
    if any(job.force for job in jobs):  # --force: redo every loop and the shared work, once, here
        shutil.rmtree(jobs[0].paths.root / "irl" / "shared", ignore_errors=True)
        for job in jobs:
            shutil.rmtree(job.paths.method_dir(str(job.method)), ignore_errors=True)
        jobs = [dataclasses.replace(job, force=False) for job in jobs]
    # MWAL shares only mu^(0), and its beta depends on its budget: its loop is never run short.
    first = next((job for job in jobs if job.method in FIRST_APPRENTICE_SHARED), None)
    before = env_steps()
    if first is not None:
        first.log(f"learn {first.method}: the first apprentice, shared with the other methods")
        _run_loop(first, load_expert_features(first.config, first.paths), max_iterations=1)
    here = {str(first.method): env_steps() - before} if first is not None else {}
    resumed = [dataclasses.replace(job, log=_log_to_stderr) for job in jobs]
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=processes, mp_context=context) as pool:
        counts = pool.map(_learn_in_child, resumed)
        return {str(j.method): n + here.get(str(j.method), 0) for j, n in zip(jobs, counts, strict=True)}


def _learn_in_child(job: StageJob) -> int:
    """One method's :func:`run_learn` in a spawned process; the env steps it took."""
    import torch

    torch.set_num_threads(1)
    run_learn(job)
    return env_steps()


def _log_to_stderr(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _preferred(
    config: Config, apprentices: list[Iteration], noise_floor: float
) -> tuple[np.ndarray, float] | None:
    """``irl.mixture = "best-within-noise"``: (the recovered reward, twice mu_E's noise floor); else None."""
    if config.irl.mixture != "best-within-noise" or not apprentices:
        return None
    ws = np.stack([it.w for it in apprentices if it.w is not None])  # every apprentice has its w
    return mean_unit_weights(ws), 2.0 * noise_floor


def _mixture_rule(uniform: bool, prefer: tuple[np.ndarray, float] | None) -> str:
    if uniform:
        return ", uniform"
    if prefer is None:
        return ""
    return f"; of those within {prefer[1]:.4f} of mu_E, the best under the mean of their unit w"


def history_record(
    method: str, config: Config, expert: dict[str, Any], result: LoopResult, wall: float
) -> HistoryRecord:
    """``history.json``: every iteration, the final margin, and the mixture of the apprentices.

    The margin t is measured against all policies found, the random pi^(0) included (max-margin: the
    distance from mu_E to the convex hull of mu^(0..n); projection: to mu_bar, a point of that hull).
    The mixture is fitted over the apprentices pi^(1..n) only, since nobody wants to run the random
    policy, so its distance to mu_E can exceed the final t. MWAL's output is their uniform mixture.
    """
    mu_expert = np.asarray(expert["mu"])
    compare = reward_comparison(config)
    apprentices = [it for it in result.iterations if it.index >= 1]
    candidates = apprentices or list(result.iterations)
    uniform = method in UNIFORM_MIXTURE
    noise_floor = float(expert["noise_floor"])
    prefer = None if uniform else _preferred(config, apprentices, noise_floor)
    mixture = fit_mixture(mu_expert, np.stack([it.mu for it in candidates]), uniform, prefer)
    iterations = tuple(
        IterationRecord(
            **iteration_to_json(it),
            distance_to_expert=float(np.linalg.norm(mu_expert - it.mu)),
            reward_vs_true=None if compare is None or it.w is None else compare(it.w),
            **_shortfall_fields(it, expert),
        )
        for it in result.iterations
    )
    return HistoryRecord(
        method=method,
        feature_map=expert["feature_map"],
        components=expert["components"],
        gamma=config.features.gamma,
        horizon=config.run.horizon,
        epsilon=config.irl.epsilon,
        stop_threshold=stop_threshold(config, expert),
        mu_expert=expert["mu"],
        mu_expert_stderr=expert["stderr"],
        noise_floor=noise_floor,
        iterations=iterations,
        final_t=result.final_t,
        final_t_over=(
            "the uniform mixture of the apprentices, in the max norm"
            if uniform
            else "pi^(0..n): the random policy and every apprentice"
        ),
        final_w=result.final_w.tolist(),
        stop_reason=result.stop_reason,
        final_t_below_noise_floor=bool(result.final_t <= noise_floor),
        mixture=MixtureRecord(
            over="pi^(1..n): the apprentices only" + _mixture_rule(uniform, prefer),
            indices=[it.index for it in candidates],
            lam=mixture.lam.tolist(),
            mu=mixture.mu.tolist(),
            distance_to_expert=mixture.distance,
            relative_distance=mixture.relative_distance,
        ),
        apprentice_env_steps=int(sum(it.metrics.get("timesteps", 0) for it in apprentices)),
        wall_s=round(wall, 3),
        shortfall_tolerance=config.apprentice.stop_gap,
    )


def _shortfall_fields(it: Iteration, expert: dict[str, Any]) -> dict[str, Any]:
    """An apprentice's shortfall under its own w and its standard error (nothing for pi^(0))."""
    if it.w is None:
        return {}
    found = shortfall(it.w, np.asarray(expert["mu"]), np.asarray(expert["stderr"]), it.mu, it.mu_stderr)
    return {"shortfall": found.value, "shortfall_stderr": found.stderr}


def reward_comparison(config: Config) -> Callable[[np.ndarray], dict[str, float]] | None:
    """In a style run (w* known): w against w*, by cosine and by EPIC over :func:`reference_states`."""
    style = config.run_style
    if not style.active:
        return None
    feature_map = feature_map_of(config)
    w_star, _ = true_weights(config)
    phi = feature_map(*reference_states(style))

    def compare(w: np.ndarray) -> dict[str, float]:
        return {"cosine": cosine_similarity(w, w_star), "epic": epic_distance(w, w_star, phi)}

    return compare


def write_irl_summary(config: Config, paths: RunPaths) -> None:
    """``irl/summary.json``: one line per configured method, once all of them are learned."""
    methods = list(config.irl.methods)
    if not all(paths.history(m).exists() for m in methods):
        return
    summary = {}
    for method in methods:
        h = load_history(paths.history(method), method)
        summary[method] = {
            "apprentices": len(h.apprentices),
            "final_t": h.final_t,
            "stop_reason": h.stop_reason,
            "mixture_lambda": h.mixture.lam,
            "mixture_relative_distance": h.mixture.relative_distance,
            "apprentice_env_steps": h.apprentice_env_steps,
            "wall_s": h.wall_s,
            "largest_shortfall": h.largest_shortfall,
            "short_of_their_w": len(h.short_of_their_w),
        }
    write_if_changed(paths.irl_summary, to_json(summary))
