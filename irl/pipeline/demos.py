"""The demos stage: roll the expert out into ``demos.npz``."""

from experts.demos import save_demos
from experts.seeding import Stream, episode_seeds
from irl.pipeline.job import StageJob
from irl.pipeline.wiring import expert_policy, rollout_runner


def run_demos(job: StageJob) -> None:
    """Roll the expert out for [demos].episodes episodes into ``demos.npz`` (on [demos] goal_region)."""
    config, paths, log = job.config, job.paths, job.log
    run = config.run
    with rollout_runner(config, demo_goals=True) as runner:
        episodes = runner.run(
            expert_policy(config, paths), episode_seeds(Stream.DEMOS, run.seed, config.demos.episodes)
        )
    save_demos(paths.demos, episodes, env_id=run.env_id, seed=run.seed)
    log(f"demos: {len(episodes)} episodes of {episodes.horizon} steps -> {paths.demos}")
