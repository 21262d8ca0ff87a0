"""The expert stage: train (or script) the demonstrator and score it on the true task."""

import time
from typing import Any

from common.files import write_json
from experts.policies import PolicySpec, Saved, Scripted
from experts.seeding import Stream, episode_seeds
from experts.training import save_model, train
from irl.config import Config
from irl.maths.stats import summarise_true_task
from irl.pipeline.freshness import Log, StageStamp
from irl.pipeline.rundir import RunPaths
from irl.pipeline.wiring import agent_settings, rollout_runner


def run_expert(config: Config, paths: RunPaths, force: bool, log: Log) -> None:
    """Train (or script) the expert and score it on [expert].eval_episodes deterministic episodes."""
    cfg, run = config.expert, config.run
    stamp = StageStamp("expert", config, paths)
    if stamp.skip(force, log):
        return
    start = time.perf_counter()
    policy: PolicySpec
    train_metrics: dict[str, Any]
    if cfg.algo == "scripted":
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
    stamp.record()
    log(
        f"expert: {metrics['algo']} success {metrics['success_rate']:.3f} "
        f"(95% CI {summary['success_ci95'][0]:.3f}-{summary['success_ci95'][1]:.3f}) over "
        f"{summary['episodes']} episodes, mean return {metrics['mean_return']:.2f}, {metrics['wall_s']:.0f} s"
    )
