"""The composition root: each pipeline stage wired from config, run folder, SB3 and the IRL maths.

Heavy imports (torch, SB3, pybullet) happen inside the stages, so ``irl report`` and config errors
answer quickly.
"""

import dataclasses
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from features import estimate_feature_expectations, get_feature_map
from irl.artifacts import (
    is_up_to_date,
    make_staging_dir,
    read_json,
    remove_leftovers,
    write_if_changed,
    write_json,
)
from irl.config import AgentConfig, Config
from irl.errors import UserError
from irl.evaluation import summarise_true_task
from irl.history import commit_iteration, load_history, load_iterations
from irl.loop import Iteration, run_irl
from irl.mixture import mixture_weights
from irl.rundir import RunPaths

Log = Callable[[str], None]


def skip_if_up_to_date(stage: str, config: Config, paths: RunPaths, force: bool, log: Log) -> bool:
    outputs, inputs = stage_io(config, paths)[stage]
    if not force and is_up_to_date(outputs, inputs):
        log(f"{stage}: up to date ({outputs[0]}); use --force to rerun")
        return True
    return False


def require(path: Path, stage: str) -> None:
    if not path.exists():
        raise UserError(f"{path} does not exist; run `irl {stage}` first")


def agent_settings(section: AgentConfig, gamma: float) -> Any:
    from experts.training import AgentSettings

    return AgentSettings(
        algo=section.algo,
        timesteps=section.timesteps,
        learning_rate=section.learning_rate,
        batch_size=section.batch_size,
        tau=section.tau,
        gamma=gamma,
        net_arch=tuple(section.net_arch),
        buffer_size=section.buffer_size,
        learning_starts=section.learning_starts,
        her_strategy=section.her_strategy,
        her_k=section.her_k,
        noise=section.noise,
        noise_sigma=section.noise_sigma,
    )


def expert_policy(config: Config, paths: RunPaths) -> Any:
    """The expert as a policy spec: the scripted controller or the trained SB3 model."""
    from experts.policies import Saved, Scripted

    metrics = read_json(paths.expert_metrics, "expert metrics", "expert")
    if metrics.get("algo") == "scripted":
        return Scripted(config.expert.scripted_gain)
    return Saved(paths.expert_model)


def rollout_runner(config: Config) -> Any:
    from experts.rollouts import RolloutRunner

    return RolloutRunner(config.run.env_id, config.run.horizon, workers=config.compute.workers)


def run_expert(config: Config, paths: RunPaths, force: bool, log: Log) -> None:
    """Train (or script) the expert and score it on the true task."""
    from experts.policies import Saved, Scripted
    from experts.seeding import Stream, episode_seeds
    from experts.training import save_model, train

    cfg, run = config.expert, config.run
    if skip_if_up_to_date("expert", config, paths, force, log):
        return
    start = time.perf_counter()
    if cfg.algo == "scripted":
        policy: Any
        policy, train_metrics = Scripted(cfg.scripted_gain), {"algo": "scripted", "timesteps": 0}
        paths.expert_model.unlink(missing_ok=True)
    else:
        log(f"expert: training {cfg.algo.upper()} + HER for {cfg.timesteps} env steps")
        model, train_metrics = train(
            agent_settings(cfg, cfg.gamma), run.env_id, run.horizon, run.seed, Stream.EXPERT_TRAIN
        )
        save_model(model, paths.expert_model)
        policy = Saved(paths.expert_model)
    with rollout_runner(config) as runner:
        episodes = runner.run(policy, episode_seeds(Stream.EXPERT_EVAL, run.seed, cfg.eval_episodes))
    summary = summarise_true_task(episodes.final_success, episodes.returns)
    metrics = {
        **train_metrics,
        "wall_s": round(time.perf_counter() - start, 3),
        **{k: v for k, v in summary.items() if k != "episodes"},
        "eval_episodes": summary["episodes"],
        "seed": run.seed,
        "env_id": run.env_id,
        "horizon": run.horizon,
    }
    write_json(paths.expert_metrics, metrics)
    log(
        f"expert: {metrics['algo']} success {metrics['success_rate']:.3f} "
        f"(95% CI {summary['success_ci95'][0]:.3f}-{summary['success_ci95'][1]:.3f}) over "
        f"{summary['episodes']} episodes, mean return {metrics['mean_return']:.2f}, {metrics['wall_s']:.0f} s"
    )


def run_demos(config: Config, paths: RunPaths, force: bool, log: Log) -> None:
    """Roll the expert out for [demos].episodes episodes into ``demos.npz``."""
    from experts.demos import save_demos
    from experts.seeding import Stream, episode_seeds

    require(paths.expert_metrics, "expert")
    if skip_if_up_to_date("demos", config, paths, force, log):
        return
    run = config.run
    with rollout_runner(config) as runner:
        episodes = runner.run(
            expert_policy(config, paths), episode_seeds(Stream.DEMOS, run.seed, config.demos.episodes)
        )
    save_demos(paths.demos, episodes, env_id=run.env_id, seed=run.seed)
    log(f"demos: {len(episodes)} episodes of {episodes.horizon} steps -> {paths.demos}")


def features_of(episodes: Any, feature_map: Any) -> np.ndarray:
    """phi of the states reached after each action, shape (E, T, k)."""
    return feature_map(episodes.achieved_goal[:, 1:], episodes.desired_goal[:, 1:])


def run_features(config: Config, paths: RunPaths, force: bool, log: Log) -> None:
    """mu_E from the demonstrations into ``expert_features.json``."""
    from experts.demos import load_demos

    require(paths.demos, "demos")
    if skip_if_up_to_date("features", config, paths, force, log):
        return
    feature_map = get_feature_map(config.features.map)
    episodes = load_demos(paths.demos, env_id=config.run.env_id, horizon=config.run.horizon)
    estimate = estimate_feature_expectations(features_of(episodes, feature_map), config.features.gamma)
    write_json(
        paths.expert_features,
        {
            "mu": estimate.mu.tolist(),
            "stderr": estimate.stderr.tolist(),
            "noise_floor": estimate.noise_floor,
            "gamma": config.features.gamma,
            "horizon": config.run.horizon,
            "episodes": estimate.episodes,
            "feature_map": feature_map.name,
            "components": list(feature_map.component_names),
        },
    )
    log(f"features: mu_E = {np.round(estimate.mu, 4).tolist()} (noise floor {estimate.noise_floor:.4f})")


def load_expert_features(config: Config, paths: RunPaths) -> dict[str, Any]:
    """``expert_features.json``, checked against the run's feature map, gamma and horizon."""
    data = read_json(paths.expert_features, "expert feature expectations", "features")
    fix = "rerun `irl features --force`"
    expected = {
        "feature_map": config.features.map,
        "gamma": config.features.gamma,
        "horizon": config.run.horizon,
    }
    for key, value in expected.items():
        if data.get(key) != value:
            raise UserError(
                f"{paths.expert_features} has {key} = {data.get(key)!r} but the config says {value!r}; {fix}"
            )
    k = get_feature_map(config.features.map).dim
    for key in ("mu", "stderr"):
        values = np.asarray(data.get(key, []), dtype=np.float64)
        if values.shape != (k,) or not np.all(np.isfinite(values)):
            raise UserError(f"{paths.expert_features}: {key} must hold {k} finite numbers; {fix}")
    return data


def apprentice_reward_weights(w: np.ndarray) -> tuple[np.ndarray, float]:
    """The reward the apprentice is trained on: r = (w / ||w||) . phi - offset.

    With a fixed horizon (no termination) neither a positive scale nor a constant changes the optimal
    policy, but both change how TD3 learns. Unit norm keeps rewards in a fixed range; the offset makes
    the best possible reward 0 (phi lies in [0, 1]^k), so the critic's near-zero initialisation is
    optimistic and drives exploration as the sparse task reward does. Measured with the first reach
    apprentice: success 1.0 after 2,000 env steps with the offset, 0.0 without.
    """
    w_unit = w / np.linalg.norm(w)
    return w_unit, float(np.clip(w_unit, 0.0, None).sum())


def matches_expert_under(
    w_unit: np.ndarray, mu_expert: np.ndarray, config: Config
) -> Callable[[np.ndarray, np.ndarray], bool]:
    """The early-stop test of an apprentice: its episodes are within ``stop_gap`` of the expert under w.

    Abbeel & Ng's analysis asks of the RL step only a policy at least as good as the expert under w
    (w.mu >= w.mu_E, up to a tolerance); training past that spends env steps the loop cannot use.
    """
    feature_map, gamma, gap = (
        get_feature_map(config.features.map),
        config.features.gamma,
        config.apprentice.stop_gap,
    )

    def is_good(achieved_goal: np.ndarray, desired_goal: np.ndarray) -> bool:
        phi = feature_map(achieved_goal[:, 1:], desired_goal[:, 1:])
        return float(w_unit @ (mu_expert - estimate_feature_expectations(phi, gamma).mu)) <= gap

    return is_good


#: The first iteration-0 random rollouts, kept to seed the replay buffer of apprentices trained from scratch.
RANDOM_EPISODES = "random_episodes.npz"


def _apprentice_seed(root_seed: int, index: int) -> int:
    return int(np.random.SeedSequence([root_seed, index]).generate_state(1)[0])


def run_learn(config: Config, paths: RunPaths, method: str, force: bool, log: Log) -> None:
    """The IRL loop of ``method`` on the Panda arm, resuming from finished iteration folders."""
    from experts.policies import Random, Saved
    from experts.rollouts import load_episodes, save_episodes
    from experts.seeding import Stream, episode_seeds
    from experts.training import EarlyStop, save_model, train

    require(paths.expert_features, "features")
    history_path, method_dir = paths.history(method), paths.method_dir(method)
    if skip_if_up_to_date(f"learn {method}", config, paths, force, log):
        return
    expert = load_expert_features(config, paths)
    mu_expert = np.asarray(expert["mu"])
    feature_map = get_feature_map(config.features.map)
    run, cfg = config.run, config.irl
    reuse = min(config.apprentice.reuse_episodes, cfg.mu_episodes)
    if reuse * run.horizon > config.apprentice.buffer_size:
        raise UserError(
            f"apprentice.reuse_episodes = {reuse} episodes of {run.horizon} steps do not fit "
            f"apprentice.buffer_size = {config.apprentice.buffer_size}; lower one or raise the other"
        )
    # Finished iterations are resumed only if they were made under the same parameters.
    params_text = paths.params("learn").read_text(encoding="utf-8")
    stamp = method_dir / "params.toml"
    if method_dir.exists() and (
        force or not stamp.is_file() or stamp.read_text(encoding="utf-8") != params_text
    ):
        shutil.rmtree(method_dir)
    method_dir.mkdir(parents=True, exist_ok=True)
    write_if_changed(stamp, params_text)
    history_path.unlink(missing_ok=True)  # stale until this run finishes
    remove_leftovers(method_dir)
    done = load_iterations(method_dir, feature_map.dim)
    if done:
        log(f"learn {method}: resuming after {len(done)} finished iteration(s)")

    runner = rollout_runner(config)
    staging: dict[int, Path] = {}
    mu_wall: dict[int, float] = {}
    apprentice_mus = {it.index: it.mu for it in done if it.index >= 1}
    scratch = agent_settings(config.apprentice, config.features.gamma)
    warm = dataclasses.replace(scratch, timesteps=config.apprentice.warm_start_timesteps)

    def train_apprentice(index: int, w: np.ndarray) -> dict[str, Any]:
        w_unit, offset = apprentice_reward_weights(w)

        def reward(achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
            return feature_map(achieved_goal, desired_goal) @ w_unit - offset

        # Warm start from the apprentice whose mu scores best under the new reward, w . mu_j.
        start_from = (
            max(apprentice_mus, key=lambda j: float(w @ apprentice_mus[j]), default=None)
            if config.apprentice.warm_start
            else None
        )
        init = None if start_from is None else paths.iteration_dir(method, start_from) / "apprentice.zip"
        early_stop = (
            EarlyStop(config.apprentice.stop_episodes, matches_expert_under(w_unit, mu_expert, config))
            if config.apprentice.stop_gap > 0
            else None
        )
        # From scratch, the buffer starts with transitions the loop collected anyway, for mu^(0).
        replay = (
            load_episodes(paths.iteration_dir(method, 0) / RANDOM_EPISODES, "rerun with `irl learn --force`")
            if start_from is None and reuse > 0
            else None
        )
        origin = "from scratch" if start_from is None else f"warm from apprentice {start_from}"
        log(f"learn {method}: iteration {index}: training {origin} on w = {np.round(w_unit, 3).tolist()}")
        seed = _apprentice_seed(run.seed, index)
        model, metrics = train(
            scratch if init is None else warm,
            run.env_id,
            run.horizon,
            seed,
            Stream.APPRENTICE_TRAIN,
            reward_fn=reward,
            init_from=init,
            early_stop=early_stop,
            replay=replay,
        )
        if metrics["stopped_early"]:
            steps = metrics["timesteps"]
            log(f"learn {method}: iteration {index}: matched the expert under w after {steps} env steps")
        folder = make_staging_dir(paths.iteration_dir(method, index))
        save_model(model, folder / "apprentice.zip")
        staging[index] = folder
        return {
            **metrics,
            "seed": seed,
            "reward_w": w_unit.tolist(),
            "reward_offset": offset,
            "warm_start_from": start_from,
        }

    def estimate_mu(index: int) -> tuple[np.ndarray, np.ndarray]:
        policy = (
            Random((run.seed, Stream.MU_ROLLOUTS)) if index == 0 else Saved(staging[index] / "apprentice.zip")
        )
        started = time.perf_counter()
        episodes = runner.run(
            policy, episode_seeds(Stream.MU_ROLLOUTS, run.seed, cfg.mu_episodes, salt=index)
        )
        estimate = estimate_feature_expectations(features_of(episodes, feature_map), config.features.gamma)
        mu_wall[index] = round(time.perf_counter() - started, 3)
        if index == 0 and reuse > 0:
            staging[0] = make_staging_dir(paths.iteration_dir(method, 0))
            save_episodes(staging[0] / RANDOM_EPISODES, episodes.take(slice(reuse)))
        return estimate.mu, estimate.stderr

    def on_iteration(iteration: Iteration) -> None:
        folder = staging.pop(iteration.index, None) or make_staging_dir(
            paths.iteration_dir(method, iteration.index)
        )
        iteration.metrics["mu_wall_s"] = mu_wall.pop(iteration.index, None)
        commit_iteration(folder, paths.iteration_dir(method, iteration.index), iteration)
        if iteration.index >= 1:
            apprentice_mus[iteration.index] = iteration.mu
        distance = np.linalg.norm(mu_expert - iteration.mu)
        log(f"learn {method}: iteration {iteration.index} done, ||mu_E - mu|| = {distance:.4f}")

    start = time.perf_counter()
    with runner:
        result = run_irl(
            method=method,  # type: ignore[arg-type]
            mu_expert=mu_expert,
            train_apprentice=train_apprentice,
            estimate_mu=estimate_mu,
            epsilon=cfg.epsilon,
            max_iterations=cfg.max_iterations,
            done=done,
            on_iteration=on_iteration,
        )
    write_json(history_path, _history_record(method, config, expert, result, time.perf_counter() - start))
    noise_floor = float(expert["noise_floor"])
    caveat = f" (below the noise floor {noise_floor:.4f} of mu_E)" if result.final_t <= noise_floor else ""
    log(f"learn {method}: {result.stop_reason} with t = {result.final_t:.4f}{caveat} -> {history_path}")


def _history_record(method: str, config: Config, expert: dict[str, Any], result: Any, wall: float) -> dict:
    mu_expert = np.asarray(expert["mu"])
    apprentices = [it for it in result.iterations if it.index >= 1]
    candidates = apprentices or list(result.iterations)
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
                "index": it.index,
                "w": None if it.w is None else it.w.tolist(),
                "t": it.t,
                "mu": it.mu.tolist(),
                "mu_stderr": it.mu_stderr.tolist(),
                "distance_to_expert": float(np.linalg.norm(mu_expert - it.mu)),
                "metrics": it.metrics,
            }
            for it in result.iterations
        ],
        "final_t": result.final_t,
        "final_w": result.final_w.tolist(),
        "stop_reason": result.stop_reason,
        "final_t_below_noise_floor": bool(result.final_t <= noise_floor),
        "mixture": {
            "indices": [it.index for it in candidates],
            "lambda": lam.tolist(),
            "mu": mu_mix.tolist(),
            "distance_to_expert": float(np.linalg.norm(mu_expert - mu_mix)),
            "relative_distance": float(np.linalg.norm(mu_expert - mu_mix) / np.linalg.norm(mu_expert)),
        },
        "apprentice_env_steps": int(sum(it.metrics.get("timesteps", 0) for it in apprentices)),
        "wall_s": round(wall, 3),
    }


def write_irl_summary(config: Config, paths: RunPaths) -> None:
    """``irl/summary.json``: one line per configured method, written once all of them are learned."""
    methods = list(config.irl.methods)
    if not all(paths.history(m).exists() for m in methods):
        return
    if is_up_to_date([paths.irl_summary], [paths.history(m) for m in methods]):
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
    write_json(paths.irl_summary, summary)


def stage_io(config: Config, paths: RunPaths) -> dict[str, tuple[list[Path], list[Path]]]:
    """(outputs, inputs) of every stage: a stage is up to date when no output is older than an input."""
    methods = list(config.irl.methods)
    histories = [paths.history(m) for m in methods]
    expert_outputs = [paths.expert_metrics] + (
        [] if config.expert.algo == "scripted" else [paths.expert_model]
    )
    return {
        "expert": (expert_outputs, [paths.params("expert")]),
        "demos": ([paths.demos], [paths.params("demos"), paths.expert_metrics]),
        "features": ([paths.expert_features], [paths.params("features"), paths.demos]),
        **{
            f"learn {m}": ([paths.history(m)], [paths.params("learn"), paths.expert_features])
            for m in methods
        },
        "evaluate": (
            [paths.evaluation, paths.evaluation_paths],
            [paths.params("evaluate"), paths.expert_metrics, *histories],
        ),
        "report": (
            [paths.report_dir / "index.html", paths.report_dir / "report.md"],
            [paths.params("report"), paths.evaluation, paths.evaluation_paths, *histories],
        ),
    }


def stage_status(config: Config, paths: RunPaths) -> dict[str, str]:
    """Each stage's state under the same freshness rule the stages use to skip."""
    states = {}
    for stage, (outputs, inputs) in stage_io(config, paths).items():
        if not all(p.exists() for p in outputs):
            states[stage] = "missing"
        else:
            states[stage] = "up to date" if is_up_to_date(outputs, inputs) else "stale (inputs changed)"
    return states
