"""The demos stage: roll the expert out into ``demos.npz``."""

from experts.demos import save_demos
from experts.seeding import Stream, episode_seeds
from irl.config import Config
from irl.pipeline.freshness import Log, StageStamp
from irl.pipeline.records import require
from irl.pipeline.rundir import RunPaths
from irl.pipeline.wiring import expert_policy, rollout_runner


def run_demos(config: Config, paths: RunPaths, force: bool, log: Log) -> None:
    """Roll the expert out for [demos].episodes episodes into ``demos.npz`` (on [demos] goal_region)."""
    require(paths.expert_metrics, "expert")
    stamp = StageStamp("demos", config, paths)
    if stamp.skip(force, log):
        return
    run = config.run
    with rollout_runner(config, demo_goals=True) as runner:
        episodes = runner.run(
            expert_policy(config, paths), episode_seeds(Stream.DEMOS, run.seed, config.demos.episodes)
        )
    save_demos(paths.demos, episodes, env_id=run.env_id, seed=run.seed)
    stamp.record()
    log(f"demos: {len(episodes)} episodes of {episodes.horizon} steps -> {paths.demos}")
