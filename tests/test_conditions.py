"""Conditions the demonstrations never saw: drawn start states, joint angles in the observation, and the
learners (TD3, DDPG, SAC, TQC) a recovered reward trains, all on the real simulator."""

import dataclasses

import numpy as np
import pytest

from common.errors import UserError
from experts.envs import (
    TRUE_REWARD,
    EnvSettings,
    EnvVariant,
    StartBox,
    make_env,
    unreachable_corner,
)
from experts.learners import SB3_ALGOS, critic_values, learner_class
from experts.policies import SB3Policy
from experts.rollouts import RolloutRunner
from experts.seeding import Stream
from experts.training import (
    AgentSettings,
    build_model,
    load_model,
    save_model,
    train,
    training_env,
)
from features import get_feature_map
from features.styles import Style
from tests.conftest import CONFIGS, TINY, sampled_rewards

BOX = StartBox((-0.08, -0.10, 0.12), (0.12, 0.10, 0.28))


def _env(variant, env_id="PandaReach-v3", seed=0):
    return make_env(EnvSettings(env_id, 20, Stream.EVALUATION, seed, variant=variant))


def test_drawn_starts_lie_in_the_box_and_leave_the_goal_alone():
    plain, drawn = _env(EnvVariant()), _env(EnvVariant(starts=BOX))
    starts = []
    for seed in range(12):
        obs_plain, _ = plain.reset(seed=seed)
        obs, info = drawn.reset(seed=seed)
        np.testing.assert_array_equal(obs["desired_goal"], obs_plain["desired_goal"])  # goals unchanged
        np.testing.assert_allclose(obs["observation"][:3], obs["achieved_goal"])  # the state says it
        assert np.all(obs["achieved_goal"] >= np.array(BOX.low) - 0.005)
        assert np.all(obs["achieved_goal"] <= np.array(BOX.high) + 0.005)
        assert bool(info["is_success"]) == (np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"]) < 0.05)
        starts.append(obs["achieved_goal"])
    assert np.ptp(np.array(starts), axis=0).min() > 0.05  # the starts spread over the box
    # panda-gym's own start is one point, far from most drawn ones
    assert np.linalg.norm(np.array(starts) - obs_plain["achieved_goal"], axis=1).max() > 0.05


def test_one_reset_seed_gives_one_start_and_the_reward_is_the_tasks():
    a, b = _env(EnvVariant(starts=BOX)), _env(EnvVariant(starts=BOX), seed=5)
    first, _ = a.reset(seed=7)
    a.reset(seed=8)
    again, _ = b.reset(seed=7)
    np.testing.assert_array_equal(first["achieved_goal"], again["achieved_goal"])
    for _ in range(5):
        obs, reward, _, _, info = b.step(np.array([0.3, -0.2, 0.1], np.float32))
        distance = np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"])
        assert reward == info[TRUE_REWARD] == -float(distance >= 0.05)  # the sparse task reward, untouched


@pytest.mark.parametrize("name", ["above", "avoid"])
def test_a_styles_start_rule_is_kept(name):
    style = Style(name)
    box = StartBox((-0.12, -0.12, 0.05), (0.12, 0.12, 0.25), start_ok=style.start_ok)  # around the zone
    env = _env(EnvVariant(starts=box))
    starts = np.array([env.reset(seed=seed)[0]["achieved_goal"] for seed in range(10)])
    assert style.start_ok(starts + np.array([0, 0, 0.005])).all() if name == "above" else True
    if name == "avoid":
        assert (style.clearance(starts) > style.geometry.zone_goal_clearance - 0.005).all()


def test_a_box_the_style_rules_out_is_an_error():
    tight = StartBox(
        (-0.05, -0.05, 0.10), (0.05, 0.05, 0.20), start_ok=Style("avoid").start_ok
    )  # in the zone
    with pytest.raises(UserError, match="no start out of 1000 draws"):
        _env(EnvVariant(starts=tight)).reset(seed=0)


def test_a_box_the_arm_cannot_reach_is_named():
    assert unreachable_corner("PandaReach-v3", BOX) is None
    assert "cannot reach" in unreachable_corner("PandaReach-v3", StartBox((0.0, 0.0, 0.1), (0.9, 0.1, 0.2)))
    assert "table" in unreachable_corner("PandaReach-v3", StartBox((0.0, 0.0, -0.1), (0.1, 0.1, 0.2)))
    assert "not below" in unreachable_corner("PandaReach-v3", StartBox((0.1, 0.0, 0.1), (0.0, 0.1, 0.2)))


def test_joint_angles_are_appended_to_the_observation():
    env = _env(EnvVariant(joint_angles=True), env_id="PandaReachJoints-v3")
    obs, _ = env.reset(seed=0)
    assert env.observation_space["observation"].shape == (13,) and obs["observation"].shape == (13,)
    neutral = env.unwrapped.robot.neutral_joint_values[:7]
    np.testing.assert_allclose(obs["observation"][6:], neutral, atol=1e-5)
    obs, *_ = env.step(np.full(7, 0.5, np.float32))
    robot = env.unwrapped.robot
    np.testing.assert_allclose(
        obs["observation"][6:], [robot.get_joint_angle(i) for i in range(7)], atol=1e-6
    )
    assert not np.allclose(obs["observation"][6:], neutral)
    assert env.observation_space.contains(obs)


def test_rollouts_of_a_variant_run_in_its_envs():
    variant = EnvVariant(joint_angles=True, starts=BOX)
    with RolloutRunner("PandaReach-v3", 5, n_envs=2, workers=2, variant=variant) as runner:
        from experts.policies import Random

        episodes = runner.run(Random((0,)), np.array([1, 2, 3]))
    assert episodes.observation.shape == (3, 6, 13)
    direct = _env(variant).reset(seed=2)[0]
    np.testing.assert_allclose(episodes.achieved_goal[1, 0], direct["achieved_goal"])


# sbx's TQC and CrossQ compile for 10 to 30 s on a fresh machine: the slow tier checks them.
LEARNERS = [
    *(("sb3", algo) for algo in SB3_ALGOS),
    ("sbx", "td3"),
    ("sbx", "sac"),
    pytest.param("sbx", "tqc", marks=pytest.mark.slow),
    pytest.param("sbx", "crossq", marks=pytest.mark.slow),
]


@pytest.mark.parametrize(("backend", "algo"), LEARNERS)
def test_each_learner_builds_relabels_with_the_learned_reward_and_loads(
    tmp_path, backend, algo, true_reward_calls
):
    """Every learner trains on w . phi only (HER relabels with it, never the env's reward), in a variant
    env, and comes back from its file acting as it did."""
    phi, w = get_feature_map("reach_rbf"), np.array([-1.0, 0.3, -0.2, 0.5])
    settings = AgentSettings(algo=algo, **TINY, backend=backend)
    model, metrics = train(
        settings,
        EnvSettings(
            "PandaReach-v3",
            20,
            Stream.TRANSFER_TRAIN,
            0,
            reward_fn=lambda ag, dg: phi(ag, dg) @ w,
            variant=EnvVariant(joint_angles=True, starts=BOX),
        ),
        progress_bar=False,
    )
    assert metrics["timesteps"] == 150 and metrics["algo"] == algo
    assert true_reward_calls == []
    rewards, achieved, desired = sampled_rewards(model)
    np.testing.assert_allclose(rewards, phi(achieved, desired) @ w, atol=1e-5)
    path = tmp_path / "model.zip"
    save_model(model, path)
    loaded = load_model(path)
    assert type(loaded) is learner_class(backend, "td3" if algo == "ddpg" else algo)  # DDPG is a TD3
    obs = {
        "observation": np.zeros((2, 13), np.float32),
        "achieved_goal": np.zeros((2, 3), np.float32),
        "desired_goal": np.full((2, 3), 0.1, np.float32),
    }
    np.testing.assert_allclose(SB3Policy(loaded)(obs), SB3Policy(model)(obs), atol=1e-6)
    _check_hold(loaded)


def _check_hold(model):
    """With ``hold`` a row's action is 0 exactly where the model's own critic rates 0 at least as high
    as the greedy action (with ``hold_margin``, less that share of the greedy action's value); elsewhere
    the greedy action stands."""
    rng = np.random.default_rng(0)
    obs = {
        "observation": rng.normal(0.0, 0.5, (64, 13)).astype(np.float32),
        "achieved_goal": rng.uniform(-0.15, 0.3, (64, 3)).astype(np.float32),
        "desired_goal": rng.uniform(-0.15, 0.3, (64, 3)).astype(np.float32),
    }
    greedy = SB3Policy(model)(obs)
    staying, acting = critic_values(model, obs, np.zeros_like(greedy)), critic_values(model, obs, greedy)
    assert staying.shape == acting.shape == (64,) and np.isfinite([staying, acting]).all()
    stays = staying >= acting
    assert 0 < stays.sum() < 64, stays.sum()  # this batch takes both branches
    np.testing.assert_array_equal(SB3Policy(model, hold=True)(obs), np.where(stays[:, None], 0.0, greedy))
    gaps = (acting - staying) / np.abs(acting)  # how much higher moving is rated, as a share of its value
    margin = float(np.median(gaps[~stays]))  # a margin that makes some rows stay, not all
    more = staying >= acting - margin * np.abs(acting)
    assert (more >= stays).all() and stays.sum() < more.sum() < 64, (stays.sum(), more.sum())
    held = SB3Policy(model, hold=True, hold_margin=margin)(obs)
    np.testing.assert_array_equal(held, np.where(more[:, None], 0.0, greedy))


def test_a_models_critic_value_is_the_mean_of_its_critics():
    import torch

    env = training_env(EnvSettings("PandaReachJoints-v3", 20, Stream.TRANSFER_TRAIN, 0))
    model = build_model(AgentSettings(algo="td3", **TINY), env, seed=0)
    env.observation_space.seed(0)
    env.action_space.seed(0)
    obs = {key: np.stack([space.sample() for _ in range(5)]) for key, space in env.observation_space.items()}
    actions = np.stack([env.action_space.sample() for _ in range(5)])
    with torch.no_grad():
        q1, q2 = model.critic(model.policy.obs_to_tensor(obs)[0], torch.as_tensor(actions))
    np.testing.assert_allclose(critic_values(model, obs, actions), ((q1 + q2) / 2).numpy()[:, 0], atol=1e-6)


def test_joint_controls_entropy_target_reaches_its_learner_alone_and_names_it():
    """[transfer] joint_target_entropy_per_dim: in joint control SAC/TQC/CrossQ get that target per action
    dimension (7 joints: 7 times it) and the learner's name says so; elsewhere the library's own."""
    from irl.config import load_config
    from irl.pipeline.wiring import transfer_settings

    config = load_config(CONFIGS / "reach_avoid.toml", ["transfer.joint_target_entropy_per_dim=-2"])
    joints, own = (transfer_settings(config, env) for env in ("PandaReachJoints-v3", "PandaReach-v3"))
    assert joints.target_entropy_per_dim == -2.0 and own.target_entropy_per_dim == -1.0
    assert joints.learner.endswith(", entropy target -2 per action dimension, entropy coefficient from 0.1")
    assert "entropy" not in own.learner
    tiny = AgentSettings(**{**TINY, "algo": "tqc", "backend": "sbx", "target_entropy_per_dim": -2.0})
    env = training_env(EnvSettings("PandaReachJoints-v3", 20, Stream.TRANSFER_TRAIN, 0))
    assert build_model(tiny, env, seed=0).target_entropy == pytest.approx(-14.0)
    plain = dataclasses.replace(tiny, target_entropy_per_dim=-1.0)
    assert build_model(plain, env, seed=0).target_entropy == pytest.approx(-7.0)  # the library's "auto"


def test_joint_controls_initial_entropy_coefficient_reaches_its_learner_alone_and_names_it():
    """[transfer] joint_initial_entropy_coef: in joint control SAC/TQC/CrossQ start their tuned entropy
    coefficient there (sbx and SB3 alike) and the learner's name says so; elsewhere the library's 1.0."""
    from irl.config import load_config
    from irl.pipeline.wiring import transfer_settings

    config = load_config(CONFIGS / "reach_avoid.toml", ["transfer.joint_initial_entropy_coef=0.1"])
    joints, own = (transfer_settings(config, env) for env in ("PandaReachJoints-v3", "PandaReach-v3"))
    assert joints.initial_entropy_coef == 0.1 and own.initial_entropy_coef == -1.0
    assert joints.learner.endswith(", entropy coefficient from 0.1")
    assert "coefficient" not in own.learner
    env = training_env(EnvSettings("PandaReachJoints-v3", 20, Stream.TRANSFER_TRAIN, 0))
    for backend in ("sbx", "sb3"):
        tiny = AgentSettings(**{**TINY, "algo": "tqc", "backend": backend, "initial_entropy_coef": 0.1})
        for settings, start in ((tiny, 0.1), (dataclasses.replace(tiny, initial_entropy_coef=-1.0), 1.0)):
            model = build_model(settings, env, seed=0)
            if backend == "sbx":
                value = float(model.ent_coef.apply({"params": model.ent_coef_state.params}))
            else:
                value = float(model.log_ent_coef.detach().exp().item())
            assert value == pytest.approx(start, rel=1e-5), (backend, settings.initial_entropy_coef)


def test_entropy_learners_add_no_action_noise():
    env = training_env(EnvSettings("PandaReach-v3", 20, Stream.TRANSFER_TRAIN, 0))
    for algo in ("sac", "tqc"):
        assert build_model(AgentSettings(algo=algo, **TINY), env, seed=0).action_noise is None
    assert build_model(AgentSettings(algo="td3", **TINY), env, seed=0).action_noise is not None
