"""One pool of rollout workers for a whole pipeline run."""

from irl.config import load_config
from irl.pipeline.wiring import one_rollout_pool, rollout_runner
from tests.conftest import CONFIGS


def test_inside_one_rollout_pool_every_stage_gets_the_same_open_runner():
    config = load_config(CONFIGS / "smoke.toml", ["compute.workers=2"])
    with one_rollout_pool():
        with rollout_runner(config) as first:
            first.start()
            pool = first._pool
        with rollout_runner(config) as second:
            assert second is first and second._pool is pool is not None  # leaving a stage kept it open
    assert first._pool is None  # the block's end closed it
    with rollout_runner(config) as alone:
        assert alone is not first and not alone.shared  # outside the block, a runner of its own
