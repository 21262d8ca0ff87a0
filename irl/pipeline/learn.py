"""The learn stage: one method's IRL loop on the Panda arm, resumable iteration by iteration.

:func:`irl.maths.loop.run_irl` owns the loop; :class:`MethodRun` gives it the two steps it calls (train an
apprentice on w, estimate a policy's mu) and persists each finished iteration. Iteration ``i`` is built
in a private staging folder (its apprentice model, then its JSON files) and renamed onto ``iter_NNN``
in one step, so a folder that exists is complete.
"""

import dataclasses
import hashlib
import json
import os
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np

from common.errors import UserError
from common.files import (
    make_staging_dir,
    read_json,
    remove_leftovers,
    to_json,
    write_if_changed,
    write_json,
    write_npz,
)
from experts.episodes import Episodes, load_episodes
from experts.policies import PolicySpec, Random, Saved, behaviour_digest
from experts.seeding import Stream, episode_seeds
from experts.training import EarlyStop, save_model, train
from features import LinearReward, estimate_feature_expectations
from irl.config import Config
from irl.maths.iteration import Iteration
from irl.maths.loop import LoopResult, run_irl
from irl.maths.methods import UNIFORM_MIXTURE, Method
from irl.maths.mixture import mixture_weights
from irl.maths.style import cosine_similarity, epic_distance, reference_states
from irl.pipeline.freshness import Digests, Log, StageStamp, read_record
from irl.pipeline.history import commit_iteration, iteration_to_json, load_history, load_iterations
from irl.pipeline.records import load_expert_features, require
from irl.pipeline.rundir import APPRENTICE_MODEL, RunPaths
from irl.pipeline.wiring import (
    agent_settings,
    apprentice_seed,
    feature_map_of,
    features_of,
    rollout_runner,
)

#: The first iteration-0 random rollouts, kept to seed the replay buffer of apprentices trained from scratch.
RANDOM_EPISODES = "random_episodes.npz"


@dataclass
class _Pending:
    """An iteration in progress: its staging folder and what the steps produced for :meth:`commit`."""

    folder: Path  # renamed onto iter_NNN when the iteration is committed
    mu_wall_s: float | None = None
    random_episodes: Episodes | None = None


class MethodRun:
    """One method's loop: resume what is still valid, train, estimate, commit, and write the history."""

    def __init__(self, config: Config, paths: RunPaths, method: str, log: Log) -> None:
        self.config, self.paths, self.log = config, paths, log
        self.method = cast(Method, method)  # a name [irl] methods was checked against
        self.expert = load_expert_features(config, paths)
        self.mu_expert = np.asarray(self.expert["mu"], dtype=np.float64)
        self.feature_map = feature_map_of(config)
        self.reuse = min(config.apprentice.reuse_episodes, config.irl.mu_episodes)
        if self.reuse * config.run.horizon > config.apprentice.buffer_size:
            raise UserError(
                f"apprentice.reuse_episodes = {self.reuse} episodes of {config.run.horizon} steps do not "
                f"fit apprentice.buffer_size = {config.apprentice.buffer_size}; lower one or raise the other"
            )
        self.scratch = agent_settings(config.apprentice, config.features.gamma)
        self.warm = dataclasses.replace(self.scratch, timesteps=config.apprentice.warm_start_timesteps)
        self.runner = rollout_runner(config, demo_goals=True)  # mu on the goals mu_E was measured on
        self.pending: dict[int, _Pending] = {}
        self.apprentice_mus: dict[int, np.ndarray] = {}
        self.shared = paths.root / "irl" / "shared"  # narrowed to the inputs' own folder by resume()

    # -- resuming --------------------------------------------------------------------------------

    def resume(self, inputs: Digests, force: bool) -> list[Iteration]:
        """The finished iterations that may be reused: only those computed from identical inputs.

        An iteration depends on the learn parameters and on mu_E as much as on its predecessors, so the
        method folder records the digests of the stage's inputs (``params/learn.toml`` and
        ``expert_features.json``); any difference (or ``--force``) starts the method afresh.
        """
        method_dir, record = self.paths.method_dir(self.method), self.paths.method_inputs(self.method)
        if method_dir.exists() and (force or read_record(record) != inputs):
            shutil.rmtree(method_dir)
        self.shared = self.shared_root(inputs, force)
        method_dir.mkdir(parents=True, exist_ok=True)
        write_json(record, inputs)
        self.paths.history(self.method).unlink(missing_ok=True)  # stale until this run finishes
        remove_leftovers(method_dir)
        done = load_iterations(method_dir, self.feature_map.dim)
        self.apprentice_mus = {it.index: it.mu for it in done if it.index >= 1}
        if done:
            self.log(f"learn {self.method}: resuming after {len(done)} finished iteration(s)")
        return done

    # -- the loop's two steps --------------------------------------------------------------------

    def train_apprentice(self, index: int, w: np.ndarray) -> dict[str, Any]:
        """Train apprentice ``index`` on r = w.phi; its model waits in the iteration's staging folder.

        Another method that reached the same w with the same parent (both start from mu_E - mu^(0)) has
        trained this very apprentice already: its model and metrics are taken from ``irl/shared/``. The unit
        w is compared to 6 decimals: the max-margin solver returns mu_E - mu^(0) to about 1e-8, and the
        learner stores rewards as float32.
        """
        reward = LinearReward.for_apprentice(self.feature_map, w)
        parent = self.warm_start_parent(w)
        model_file = self.staging(index).folder / APPRENTICE_MODEL
        parent_model = None if parent is None else self.paths.apprentice_model(self.method, parent)
        shared = self.shared_entry(
            "apprentice",
            index=index,
            w=np.round(reward.w, 6).tolist(),
            parent=None if parent_model is None else behaviour_digest(parent_model),
        )
        if (shared / "metrics.json").is_file():
            shutil.copyfile(shared / APPRENTICE_MODEL, model_file)
            self.log(
                f"learn {self.method}: iteration {index}: the same apprentice as another method's; reused"
            )
            return {
                **read_json(shared / "metrics.json", "shared apprentice", "learn --force"),
                "shared": True,
            }
        origin = "from scratch" if parent is None else f"warm from apprentice {parent}"
        w_shown = np.round(reward.w, 3).tolist()
        self.log(f"learn {self.method}: iteration {index}: training {origin} on w = {w_shown}")
        seed = apprentice_seed(self.config.run.seed, index)
        model, metrics = train(
            self.scratch if parent is None else self.warm,
            self.config.run.env_id,
            self.config.run.horizon,
            seed,
            Stream.APPRENTICE_TRAIN,
            reward_fn=reward,
            init_from=parent_model,
            early_stop=self.early_stop(reward),
            replay=self.replayed_episodes() if parent is None else None,
            goal_ok=self.config.goal_filter(),
        )
        if metrics["stopped_early"]:
            self.log(
                f"learn {self.method}: iteration {index}: matched the expert under w after "
                f"{metrics['timesteps']} env steps"
            )
        save_model(model, model_file)
        result = {
            **metrics,
            "seed": seed,
            "reward_w": reward.w.tolist(),
            "reward_offset": reward.offset,
            "warm_start_from": parent,
        }
        publish(shared, {"metrics.json": to_json(result)}, {APPRENTICE_MODEL: model_file})
        return {**result, "shared": False}

    def estimate_mu(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """mu and its standard error of policy ``index`` (0: uniform random) from fresh rollouts, or from
        ``irl/shared/`` when another method has rolled out the same policy on the same seeds."""
        run = self.config.run
        pending = self.staging(index)
        model_file = pending.folder / APPRENTICE_MODEL
        policy: PolicySpec = Random((run.seed, Stream.MU_ROLLOUTS)) if index == 0 else Saved(model_file)
        shared = self.shared_entry(
            "mu", index=index, policy="random" if index == 0 else behaviour_digest(model_file)
        )
        if (shared / "mu.json").is_file():
            record = read_json(shared / "mu.json", "shared mu", "learn --force")
            pending.mu_wall_s = 0.0
            if index == 0 and self.reuse > 0:
                pending.random_episodes = load_episodes(shared / RANDOM_EPISODES, "rerun `irl learn --force`")
            return np.asarray(record["mu"]), np.asarray(record["stderr"])
        seeds = episode_seeds(Stream.MU_ROLLOUTS, run.seed, self.config.irl.mu_episodes, salt=index)
        started = time.perf_counter()
        episodes = self.runner.run(policy, seeds)
        estimate = estimate_feature_expectations(
            features_of(episodes, self.feature_map), self.config.features.gamma
        )
        pending.mu_wall_s = round(time.perf_counter() - started, 3)
        arrays: dict[str, dict[str, np.ndarray]] = {}
        if index == 0 and self.reuse > 0:
            pending.random_episodes = episodes.take(slice(self.reuse))
            arrays[RANDOM_EPISODES] = pending.random_episodes.arrays()
        record = {"mu": estimate.mu.tolist(), "stderr": estimate.stderr.tolist()}
        publish(shared, {"mu.json": to_json(record)}, arrays=arrays)
        return estimate.mu, estimate.stderr

    def commit(self, iteration: Iteration) -> None:
        """Write iteration ``i``'s files into its staging folder and rename it onto ``iter_NNN``."""
        pending = self.staging(iteration.index)
        iteration.metrics["mu_wall_s"] = pending.mu_wall_s
        if pending.random_episodes is not None:
            write_npz(pending.folder / RANDOM_EPISODES, pending.random_episodes.arrays())
        commit_iteration(pending.folder, self.paths.iteration_dir(self.method, iteration.index), iteration)
        del self.pending[iteration.index]
        if iteration.index >= 1:
            self.apprentice_mus[iteration.index] = iteration.mu
        distance = np.linalg.norm(self.mu_expert - iteration.mu)
        self.log(f"learn {self.method}: iteration {iteration.index} done, ||mu_E - mu|| = {distance:.4f}")

    # -- work shared between methods -------------------------------------------------------------

    def shared_root(self, inputs: Digests, force: bool) -> Path:
        """``irl/shared/<digest of the stage inputs>/``; folders of other inputs are stale and removed,
        and ``--force`` redoes the shared work too."""
        name = hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()[:16]
        base = self.paths.root / "irl" / "shared"
        for stale in base.glob("*"):
            if stale.is_dir() and (force or stale.name != name) and not stale.name.startswith("."):
                shutil.rmtree(stale, ignore_errors=True)
        return base / name

    def shared_entry(self, kind: str, **key: Any) -> Path:
        """The folder of one piece of shared work, named by the digest of everything it depends on."""
        text = json.dumps({"kind": kind, **key}, sort_keys=True)
        return self.shared / f"{kind}-{hashlib.sha256(text.encode()).hexdigest()[:24]}"

    # -- what the steps are built from -----------------------------------------------------------

    def staging(self, index: int) -> _Pending:
        if index not in self.pending:
            self.pending[index] = _Pending(make_staging_dir(self.paths.iteration_dir(self.method, index)))
        return self.pending[index]

    def warm_start_parent(self, w: np.ndarray) -> int | None:
        """The earlier apprentice whose mu scores best under the new w (w . mu_j), if warm starts are on."""
        if not self.config.apprentice.warm_start or not self.apprentice_mus:
            return None
        return max(self.apprentice_mus, key=lambda j: float(w @ self.apprentice_mus[j]))

    def early_stop(self, reward: LinearReward) -> EarlyStop | None:
        """Stop once the apprentice's recent episodes are within ``stop_gap`` of the expert under w."""
        gap, gamma = self.config.apprentice.stop_gap, self.config.features.gamma
        if gap <= 0:
            return None
        return EarlyStop(
            self.config.apprentice.stop_episodes,
            lambda achieved, desired: reward.gap_to(self.mu_expert, achieved, desired, gamma) <= gap,
        )

    def replayed_episodes(self) -> Episodes | None:
        """Iteration 0's random episodes, which start the buffer of an apprentice trained from scratch."""
        if self.reuse == 0:
            return None
        path = self.paths.iteration_dir(self.method, 0) / RANDOM_EPISODES
        return load_episodes(path, "rerun with `irl learn --force`")

    # -- the whole stage -------------------------------------------------------------------------

    def run(self, inputs: Digests, force: bool) -> None:
        done = self.resume(inputs, force)
        start = time.perf_counter()
        with self.runner:
            result = run_irl(
                method=self.method,
                mu_expert=self.mu_expert,
                train_apprentice=self.train_apprentice,
                estimate_mu=self.estimate_mu,
                epsilon=self.config.irl.epsilon,
                max_iterations=self.config.irl.max_iterations,
                done=done,
                on_iteration=self.commit,
                constant_mu=1.0 - self.config.features.gamma**self.config.run.horizon,
            )
        history_path = self.paths.history(self.method)
        wall = time.perf_counter() - start
        write_json(history_path, history_record(self.method, self.config, self.expert, result, wall))
        noise_floor = float(self.expert["noise_floor"])
        caveat = (
            f" (below the noise floor {noise_floor:.4f} of mu_E)" if result.final_t <= noise_floor else ""
        )
        outcome = f"{result.stop_reason} with t = {result.final_t:.4f}{caveat}"
        self.log(f"learn {self.method}: {outcome} -> {history_path}")


def publish(
    folder: Path,
    texts: dict[str, str],
    files: dict[str, Path] | None = None,
    arrays: dict[str, dict[str, np.ndarray]] | None = None,
) -> None:
    """Write a shared entry in a staging folder and rename it onto ``folder`` in one step; when another
    method got there first (both are the same work), keep theirs."""
    folder.parent.mkdir(parents=True, exist_ok=True)
    staging = make_staging_dir(folder)
    for name, text in texts.items():
        (staging / name).write_text(text, encoding="utf-8")
    for name, source in (files or {}).items():
        shutil.copyfile(source, staging / name)
    for name, content in (arrays or {}).items():
        write_npz(staging / name, content)
    try:
        os.replace(staging, folder)
    except OSError:  # the folder exists and is not empty: the same entry, already published
        shutil.rmtree(staging, ignore_errors=True)


def run_learn(config: Config, paths: RunPaths, method: str, force: bool, log: Log) -> None:
    """The IRL loop of ``method``, skipped when its history is up to date, resumed where it can be."""
    require(paths.expert_features, "features")
    stamp = StageStamp(f"learn {method}", config, paths)
    if stamp.skip(force, log):
        return
    MethodRun(config, paths, method, log).run(stamp.inputs, force)
    stamp.record()


def run_learn_stage(
    config: Config, paths: RunPaths, force: bool, log: Log, methods: Sequence[str] | None = None
) -> None:
    """``irl learn``: the loop of each method (every one of [irl] methods by default), then the summary."""
    for method in config.irl.methods if methods is None else methods:
        run_learn(config, paths, method, force, log)
    write_irl_summary(config, paths)


def history_record(
    method: str, config: Config, expert: dict[str, Any], result: LoopResult, wall: float
) -> dict:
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
    if uniform:
        lam = np.full(len(candidates), 1.0 / len(candidates))
    else:
        lam = mixture_weights(mu_expert, np.stack([it.mu for it in candidates]))
    mu_mix = lam @ np.stack([it.mu for it in candidates])
    noise_floor = float(expert["noise_floor"])
    return {
        "method": method,
        "feature_map": expert["feature_map"],
        "components": expert["components"],
        "gamma": config.features.gamma,
        "horizon": config.run.horizon,
        "epsilon": config.irl.epsilon,
        "mu_expert": expert["mu"],
        "mu_expert_stderr": expert["stderr"],
        "noise_floor": noise_floor,
        "iterations": [
            {
                **iteration_to_json(it),
                "distance_to_expert": float(np.linalg.norm(mu_expert - it.mu)),
                **({} if compare is None or it.w is None else {"reward_vs_true": compare(it.w)}),
            }
            for it in result.iterations
        ],
        "final_t": result.final_t,
        "final_t_over": (
            "the uniform mixture of the apprentices, in the max norm"
            if uniform
            else "pi^(0..n): the random policy and every apprentice"
        ),
        "final_w": result.final_w.tolist(),
        "stop_reason": result.stop_reason,
        "final_t_below_noise_floor": bool(result.final_t <= noise_floor),
        "mixture": {
            "over": "pi^(1..n): the apprentices only" + (", uniform" if uniform else ""),
            "indices": [it.index for it in candidates],
            "lambda": lam.tolist(),
            "mu": mu_mix.tolist(),
            "distance_to_expert": float(np.linalg.norm(mu_expert - mu_mix)),
            "relative_distance": float(np.linalg.norm(mu_expert - mu_mix) / np.linalg.norm(mu_expert)),
        },
        "apprentice_env_steps": int(sum(it.metrics.get("timesteps", 0) for it in apprentices)),
        "wall_s": round(wall, 3),
    }


def reward_comparison(config: Config) -> Callable[[np.ndarray], dict[str, float]] | None:
    """In a style run (w* known): w against w*, by cosine and by EPIC over :func:`reference_states`."""
    style = config.run_style
    if not style.active:
        return None
    feature_map = feature_map_of(config)
    w_star, _ = style.true_weights(feature_map.dim - 1)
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
            "apprentices": len(h["iterations"]) - 1,
            "final_t": h["final_t"],
            "stop_reason": h["stop_reason"],
            "mixture_lambda": h["mixture"]["lambda"],
            "mixture_relative_distance": h["mixture"]["relative_distance"],
            "apprentice_env_steps": h["apprentice_env_steps"],
            "wall_s": h["wall_s"],
        }
    write_if_changed(paths.irl_summary, to_json(summary))
