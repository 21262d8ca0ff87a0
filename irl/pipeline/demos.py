"""The demos stage: roll the expert out into ``demos.npz``."""

from experts.demos import load_demos, require_episodes, save_demos
from experts.episodes import load_episodes
from experts.seeding import Stream, episode_seeds
from irl.config import Config
from irl.pipeline.freshness import Log
from irl.pipeline.job import StageJob
from irl.pipeline.records import expert_policy
from irl.pipeline.rundir import RunPaths
from irl.pipeline.wiring import rollout_runner


def run_demos(job: StageJob) -> None:
    """Roll the expert out for [demos].episodes episodes into ``demos.npz`` (on [demos] goal_region); with
    an imported [demos] source, take its first [demos].episodes episodes."""
    config, paths, log = job.config, job.paths, job.log
    run = config.run
    if config.demos.imported:
        episodes = load_episodes(paths.expert_episodes, "rerun `irl expert --force`")
        require_episodes(config.demos.source, len(episodes), config.demos.episodes)  # [demos] may have grown
        save_demos(
            paths.demos, episodes.take(slice(0, config.demos.episodes)), env_id=run.env_id, seed=run.seed
        )
        log(f"demos: the first {config.demos.episodes} episodes of {config.demos.source} -> {paths.demos}")
        return
    with rollout_runner(config, demo_goals=True) as runner:
        episodes = runner.run(
            expert_policy(config, paths), episode_seeds(Stream.DEMOS, run.seed, config.demos.episodes)
        )
    save_demos(paths.demos, episodes, env_id=run.env_id, seed=run.seed)
    log(f"demos: {len(episodes)} episodes of {episodes.horizon} steps -> {paths.demos}")


def export_demos(config: Config, paths: RunPaths, dataset_id: str, log: Log) -> None:
    """Write the run's ``demos.npz`` as the new local Minari dataset ``dataset_id``, with the env's spec."""
    from experts.minari_io import export_episodes

    run = config.run
    episodes = load_demos(paths.demos, env_id=run.env_id, horizon=run.horizon)
    source = config.demos.source if config.demos.imported else f"the {config.expert.algo} expert"
    folder = export_episodes(
        episodes,
        dataset_id,
        run.env_id,
        algorithm=config.expert.algo if not config.demos.imported else "imported",
        description=(
            f"{len(episodes)} demonstrations of {source} (style {config.run_style.name}) on {run.env_id} "
            f"with a fixed horizon of {run.horizon} steps, by apprentice-irl (run seed {run.seed})"
        ),
    )
    log(f"demos: {len(episodes)} episodes -> Minari dataset {dataset_id!r} ({folder})")
