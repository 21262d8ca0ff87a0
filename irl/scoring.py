"""The evaluate stage: every policy of the run scored on the true task, on seeds no stage trained on."""

import time
from pathlib import Path
from typing import Any

import numpy as np

from features import estimate_feature_expectations, get_feature_map
from irl.artifacts import read_json, write_json, write_npz
from irl.config import Config
from irl.errors import UserError
from irl.evaluation import summarise_true_task
from irl.history import load_history
from irl.rundir import RunPaths
from irl.stages import (
    Log,
    expert_policy,
    features_of,
    load_expert_features,
    require,
    rollout_runner,
    skip_if_up_to_date,
)
from irl.stats import normalised


def mixture_episodes(runner: Any, policies: list[Any], lam: np.ndarray, seeds: np.ndarray, rng: Any) -> Any:
    """Run a mixture: each episode is played by one component drawn with probability lam."""
    from experts.rollouts import Episodes

    choice = rng.choice(len(policies), size=len(seeds), p=lam)
    parts, order = [], []
    for j, policy in enumerate(policies):
        mine = np.flatnonzero(choice == j)
        if mine.size:
            parts.append(runner.run(policy, seeds[mine]))
            order.append(mine)
    episodes = Episodes.concatenate(parts)
    restore = np.argsort(np.concatenate(order))
    return episodes.take(restore)


def run_evaluate(config: Config, paths: RunPaths, force: bool, log: Log) -> None:
    """Score expert, random, every apprentice and each mixture into ``evaluation.json``."""
    from experts.policies import Random, Saved
    from experts.seeding import Stream, episode_seeds, stream_rng

    methods = list(config.irl.methods)
    for method in methods:
        require(paths.history(method), f"learn --method {method}")
    if skip_if_up_to_date("evaluate", config, paths, force, log):
        return
    start = time.perf_counter()
    run = config.run
    expert_features = load_expert_features(config, paths)
    mu_expert = np.asarray(expert_features["mu"])
    feature_map = get_feature_map(config.features.map)
    expert_metrics = read_json(paths.expert_metrics, "expert metrics", "expert")
    seeds = episode_seeds(Stream.EVALUATION, run.seed, config.evaluate.episodes)
    runner = rollout_runner(config)
    try:
        scored: dict[str, Any] = {}
        path_arrays: dict[str, np.ndarray] = {}

        def score(name: str, kind: str, episodes: Any, train_steps: int, **extra: Any) -> None:
            estimate = estimate_feature_expectations(
                features_of(episodes, feature_map), config.features.gamma
            )
            scored[name] = {
                "kind": kind,
                **summarise_true_task(episodes.final_success, episodes.returns),
                "mu": estimate.mu.tolist(),
                "mu_distance": float(np.linalg.norm(estimate.mu - mu_expert)),
                "train_env_steps": int(train_steps),
                **extra,
            }
            keep = config.report.path_episodes
            path_arrays[f"{name}/achieved_goal"] = episodes.achieved_goal[:keep].astype(np.float32)
            path_arrays[f"{name}/desired_goal"] = episodes.desired_goal[:keep, 0].astype(np.float32)
            entry = scored[name]
            log(f"evaluate: {name}: success {entry['success_rate']:.3f}, return {entry['mean_return']:.2f}")

        score(
            "expert",
            "expert",
            runner.run(expert_policy(config, paths), seeds),
            expert_metrics.get("timesteps", 0),
        )
        random_policy = Random((run.seed, Stream.EVALUATION))
        score("random", "random", runner.run(random_policy, seeds), 0)
        for method in methods:
            history = load_history(paths.history(method), method)
            policies: dict[int, Any] = {}
            steps: dict[int, int] = {}
            lineage_steps: dict[int, int] = {}
            for it in history["iterations"][1:]:
                model_path = paths.iteration_dir(method, it["index"]) / "apprentice.zip"
                policies[it["index"]] = Saved(model_path)
                steps[it["index"]] = it["metrics"].get("timesteps", 0)
                # A warm-started apprentice also embodies the training of the one it started from.
                parent = it["metrics"].get("warm_start_from")
                lineage_steps[it["index"]] = steps[it["index"]] + lineage_steps.get(parent, 0)
                score(
                    f"{method}/apprentice_{it['index']}",
                    "apprentice",
                    runner.run(policies[it["index"]], seeds),
                    lineage_steps[it["index"]],
                    method=method,
                    iteration=it["index"],
                    t=it["t"],
                )
            mixture = history["mixture"]
            if not all(i in policies for i in mixture["indices"]):
                raise UserError(
                    f"{paths.history(method)}: its mixture names policies without a model; rerun learn"
                )
            lam = np.asarray(mixture["lambda"])
            rng = stream_rng(Stream.EVALUATION, run.seed, salt=1 + methods.index(method))
            episodes = mixture_episodes(runner, [policies[i] for i in mixture["indices"]], lam, seeds, rng)
            score(
                f"{method}/mixture",
                "mixture",
                episodes,
                sum(steps.values()),
                method=method,
                lam=lam.tolist(),
                indices=mixture["indices"],
            )
    finally:
        runner.close()
    _add_normalised_scores(scored)
    write_npz(paths.evaluation_paths, path_arrays)
    write_json(
        paths.evaluation,
        {
            "episodes": config.evaluate.episodes,
            "seed": run.seed,
            "mu_expert_demos": mu_expert.tolist(),
            "components": list(feature_map.component_names),
            "policies": scored,
            "wall_s": round(time.perf_counter() - start, 3),
        },
    )
    log(f"evaluate: {len(scored)} policies -> {paths.evaluation}")


def _add_normalised_scores(scored: dict[str, Any]) -> None:
    expert, random = scored["expert"], scored["random"]
    for entry in scored.values():
        for metric in ("success_rate", "mean_return"):
            entry[f"normalised_{metric}"] = normalised(entry[metric], random[metric], expert[metric])


def load_evaluation(path: Path) -> dict[str, Any]:
    data = read_json(path, "evaluation", "evaluate")
    if not isinstance(data, dict) or "policies" not in data or "expert" not in data["policies"]:
        raise UserError(f"{path} is not an evaluation file; rerun `irl evaluate --force`")
    return data
