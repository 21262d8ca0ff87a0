"""Evaluation reuses work: a mixture is drawn from its components' own episodes, and a model whose
networks equal another's is played once."""

import numpy as np

from experts.envs import EnvSettings
from experts.policies import Saved, Scripted, behaviour_digest
from experts.rollouts import RolloutRunner
from experts.seeding import Stream, episode_seeds
from experts.training import AgentSettings, save_model, train
from irl.bench import mixture_episodes
from irl.pipeline.evaluate import mixture_draw, mixture_of
from tests.conftest import TINY


def test_a_mixture_from_its_components_episodes_equals_rolling_it_out(tmp_path):
    model, _ = train(
        AgentSettings(algo="td3", **{**TINY, "timesteps": 120}),
        EnvSettings("PandaReach-v3", 20, Stream.APPRENTICE_TRAIN, 0),
    )
    save_model(model, tmp_path / "a.zip")
    policies = [Scripted(1.0), Saved(tmp_path / "a.zip")]
    seeds = episode_seeds(Stream.EVALUATION, 0, 24)
    lam = np.array([0.4, 0.6])
    with RolloutRunner("PandaReach-v3", 20, n_envs=8) as runner:
        rolled = mixture_episodes(runner, policies, lam, seeds, np.random.default_rng(5))
        components = [runner.run(p, seeds) for p in policies]
    drawn = mixture_of(components, mixture_draw(lam, len(seeds), np.random.default_rng(5)))
    for name, array in rolled.arrays().items():
        np.testing.assert_allclose(drawn.arrays()[name], array, atol=1e-6, err_msg=name)
    assert 0 < (drawn.action[:, 0] == components[0].action[:, 0]).all(axis=1).sum() < len(seeds)  # both used


def test_models_with_equal_networks_have_one_behaviour_digest(tmp_path):
    settings = AgentSettings(algo="td3", **{**TINY, "timesteps": 120})
    for name in ("a", "b"):  # the same seed twice: equal networks, files saved at different times
        model, _ = train(settings, EnvSettings("PandaReach-v3", 20, Stream.APPRENTICE_TRAIN, 0))
        save_model(model, tmp_path / f"{name}.zip")
    other, _ = train(settings, EnvSettings("PandaReach-v3", 20, Stream.APPRENTICE_TRAIN, 1))
    save_model(other, tmp_path / "c.zip")
    assert behaviour_digest(tmp_path / "a.zip") == behaviour_digest(tmp_path / "b.zip")
    assert behaviour_digest(tmp_path / "a.zip") != behaviour_digest(tmp_path / "c.zip")
    (tmp_path / "bad.zip").write_bytes(b"not a zip")
    assert behaviour_digest(tmp_path / "bad.zip") is None and behaviour_digest(tmp_path / "none.zip") is None


def test_evaluate_takes_the_expert_stages_episodes_only_where_they_cover_its_seeds(tmp_path):
    from experts.episodes import save_episodes
    from irl.pipeline.evaluate import _stored_expert_episodes
    from irl.pipeline.rundir import RunPaths

    paths = RunPaths(tmp_path)
    paths.expert_episodes.parent.mkdir()
    seeds = episode_seeds(Stream.EVALUATION, 0, 6)
    with RolloutRunner("PandaReach-v3", 5, n_envs=3) as runner:
        save_episodes(paths.expert_episodes, runner.run(Scripted(), seeds))
    fewer = _stored_expert_episodes(paths, seeds[:4])
    assert fewer is not None and np.array_equal(fewer.seeds, seeds[:4])  # a prefix: the first episodes
    assert _stored_expert_episodes(paths, episode_seeds(Stream.EVALUATION, 0, 8)) is None  # too few
    assert _stored_expert_episodes(paths, episode_seeds(Stream.EVALUATION, 1, 4)) is None  # other seeds
