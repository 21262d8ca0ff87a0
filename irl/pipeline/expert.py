"""The expert stage: train (or script) the demonstrator and score it on the true task; or, with an
imported ``[demos] source``, read that dataset (checked against the run) and score its episodes."""

import tempfile
import time
from pathlib import Path
from typing import Any

from common.errors import UserError
from common.records import write_record
from experts.demos import load_demos, require_episodes
from experts.episodes import Episodes, save_episodes
from experts.policies import PolicySpec, Saved, Scripted
from experts.rollouts import RolloutRunner
from experts.seeding import Stream, episode_seeds
from experts.training import PeriodicCheck, save_model, train
from features.maps import REACH_THRESHOLD
from irl.config import Config
from irl.maths.stats import summarise_true_task
from irl.maths.style import summarise_style
from irl.pipeline.job import StageJob
from irl.pipeline.schemas import ExpertMetrics
from irl.pipeline.wiring import agent_settings, env_settings, rollout_runner, stage_learner, true_reward


def periodic_check(config: Config, runner: RolloutRunner, scratch: Path) -> PeriodicCheck | None:
    """The expert's stopping rule: deterministic success on [expert] check_episodes seeds of its own
    stream (disjoint from the evaluation's), every check_every env steps."""
    cfg = config.expert
    if cfg.check_every == 0:
        return None
    runner.start()  # the workers get ready while the first check_every steps train
    seeds = episode_seeds(Stream.EXPERT_EVAL, config.run.seed, cfg.check_episodes)

    def success(model: Any) -> float:  # an SB3 model
        save_model(model, scratch)
        return float(runner.run(Saved(scratch), seeds).final_success.mean())

    return PeriodicCheck(cfg.check_every, success, cfg.check_success)


def train_expert(
    config: Config, runner: RolloutRunner, scratch: Path, progress_bar: bool | None = None
) -> tuple[Any, dict[str, Any]]:
    """The [expert] learner on the true reward (r* in a style run), stopped by :func:`periodic_check`."""
    cfg, run = config.expert, config.run
    return train(
        agent_settings(cfg, cfg.gamma),
        env_settings(config, Stream.EXPERT_TRAIN, run.seed, reward_fn=true_reward(config)),
        check=periodic_check(config, runner, scratch),
        progress_bar=progress_bar,
    )


def run_expert(job: StageJob) -> None:
    """Train (or script) the expert and score it on [expert].eval_episodes deterministic episodes.

    With a style, a trained expert learns r* (HER relabels with r* too), and w* is stored with it.
    """
    config, paths, log = job.config, job.paths, job.log
    cfg, run, style = config.expert, config.run, config.run_style
    start = time.perf_counter()
    if config.demos.imported:
        _import_demonstrations(job)
        return
    policy: PolicySpec
    train_metrics: dict[str, Any]
    with rollout_runner(config) as runner, tempfile.TemporaryDirectory() as tmp:
        if cfg.algo == "scripted":
            policy, train_metrics = Scripted(cfg.scripted_gain, style), {"algo": "scripted", "timesteps": 0}
            paths.expert_model.unlink(missing_ok=True)
        else:
            on = "the task reward" if not style.active else f"task reward + {style.name} style cost"
            learner = stage_learner("expert", config)
            log(f"expert: training {learner} on {on}, at most {cfg.timesteps} env steps")
            model, train_metrics = train_expert(config, runner, Path(tmp) / "check.zip")
            save_model(model, paths.expert_model)
            policy = Saved(paths.expert_model)
        # On the evaluation seeds, so that the evaluate stage's expert row is these very episodes.
        episodes = runner.run(policy, episode_seeds(Stream.EVALUATION, run.seed, cfg.eval_episodes))
    save_episodes(paths.expert_episodes, episodes)
    metrics = expert_metrics(config, train_metrics, episodes, round(time.perf_counter() - start, 3))
    write_record(paths.expert_metrics, metrics)
    _log_scores(job, metrics)


def _import_demonstrations(job: StageJob) -> None:
    """No expert: the imported dataset's episodes, in its order, stand where the expert's would, scored
    from their own states (``expert/episodes.npz``, ``expert/metrics.json`` with algo "imported")."""
    config, paths = job.config, job.paths
    start = time.perf_counter()
    episodes = imported_episodes(config)
    paths.expert_model.unlink(missing_ok=True)
    save_episodes(paths.expert_episodes, episodes)
    training = {"algo": "imported", "timesteps": 0, "source": config.demos.source}
    metrics = expert_metrics(config, training, episodes, round(time.perf_counter() - start, 3))
    write_record(paths.expert_metrics, metrics)
    _log_scores(job, metrics)


def imported_episodes(config: Config) -> Episodes:
    """Every episode of the ``[demos] source`` dataset, checked against the run."""
    demos, run = config.demos, config.run
    if demos.source_is_file:
        path, fix = Path(demos.source), "point [demos] source at a file that `irl demos` wrote"
        if not path.is_file():
            raise UserError(f"[demos] source {path} does not exist; {fix}")
        episodes = load_demos(path, env_id=run.env_id, horizon=run.horizon, fix=fix)
        require_episodes(f"demonstrations {path}", len(episodes), demos.episodes)
        return episodes
    from experts.minari_io import import_episodes

    return import_episodes(
        demos.source,
        env_id=run.env_id,
        horizon=run.horizon,
        episodes=demos.episodes,
        threshold=REACH_THRESHOLD,
        short=demos.short_episodes,
    )


def _log_scores(job: StageJob, metrics: ExpertMetrics) -> None:
    style = job.config.run_style
    kept = (
        "" if metrics.style is None else f", {style.name} violated in {metrics.style['violation_rate']:.1%}"
    )
    low, high = metrics.success_ci95
    job.log(
        f"expert: {metrics.algo} success {metrics.success_rate:.3f} (95% CI {low:.3f}-{high:.3f}) over "
        f"{metrics.eval_episodes} episodes, mean return {metrics.mean_return:.2f}{kept}, "
        f"{metrics.wall_s:.0f} s"
    )


def expert_metrics(
    config: Config, training: dict[str, Any], episodes: Episodes, wall_s: float
) -> ExpertMetrics:
    """``expert/metrics.json``: its training, its true-task scores and, in a style run, the style kept
    and w*, c of r*."""
    summary, run, reward = (
        summarise_true_task(episodes.final_success, episodes.returns),
        config.run,
        true_reward(config),
    )
    style_entry: dict[str, Any] = {}
    if reward is not None:
        style_entry = {
            "style": summarise_style(config.run_style, episodes.achieved_goal, episodes.desired_goal),
            "w_star": reward.w.tolist(),
            "c_star": -reward.offset,
        }
    return ExpertMetrics(
        algo=training["algo"],
        timesteps=training["timesteps"],
        training=training,
        wall_s=wall_s,
        success_rate=summary["success_rate"],
        success_ci95=summary["success_ci95"],
        mean_return=summary["mean_return"],
        return_ci95=summary["return_ci95"],
        eval_episodes=summary["episodes"],
        seed=run.seed,
        env_id=run.env_id,
        horizon=run.horizon,
        **style_entry,
    )
