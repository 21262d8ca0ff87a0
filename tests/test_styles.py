"""Styles: realisable true rewards, the rule on hand-made paths, goal filters, the scripted style experts,
the learned-versus-true reward measures, and bad style configs."""

import json
import shutil

import numpy as np
import pytest

from common.errors import UserError
from experts.envs import EnvSettings, make_env
from experts.policies import Scripted
from experts.rollouts import RolloutRunner
from experts.seeding import Stream, episode_seeds
from features import estimate_feature_expectations, get_feature_map
from features.maps import MAP_STYLE, REACH_THRESHOLD
from features.styles import EE_START, FEATURE_BAND, GOAL_HIGH, GOAL_LOW, Style, StyleGeometry
from irl.cli import main
from irl.maths.style import cosine_similarity, epic_distance, reference_states, summarise_style
from irl.pipeline.wiring import features_of
from tests.conftest import TINY, sampled_rewards

STYLES = ("above", "avoid")
MAP_STYLE_INVERSE = {style: name for name, style in MAP_STYLE.items()}


def _states(rng, n):
    goals = rng.uniform(GOAL_LOW, GOAL_HIGH, size=(n, 3))
    scale = np.where(rng.random((n, 1)) < 0.5, 0.03, 0.2)
    return goals + rng.normal(size=(n, 3)) * scale, goals


@pytest.mark.parametrize("name", STYLES)
def test_the_style_reward_is_exactly_w_star_dot_phi_plus_c(name):
    style = Style(name, StyleGeometry(cost=7.0))
    phi = get_feature_map(MAP_STYLE_INVERSE[name], style.geometry)
    achieved, desired = _states(np.random.default_rng(2), 5000)
    w_star, c = style.true_weights(phi.dim - 1)
    r_star = style.true_reward(achieved, desired, REACH_THRESHOLD)
    np.testing.assert_allclose(phi(achieved, desired) @ w_star + c, r_star, atol=1e-12)
    # Both the task part and the style part vary over the sample, so the check is not vacuous.
    assert len(np.unique(np.round(r_star, 6))) > 10
    assert 0 < style.violating(achieved, desired).mean() < 1


def test_the_style_feature_is_1_where_the_rule_is_broken_and_0_beyond_its_band():
    for name in STYLES:
        style = Style(name)
        achieved, desired = _states(np.random.default_rng(3), 4000)
        feature = style.feature(achieved, desired)[..., 0]
        depth = style.depth(achieved, desired)
        assert np.all(feature[style.violating(achieved, desired)] == 1.0)
        assert np.all(feature[depth <= -FEATURE_BAND] == 0.0)
        band = (depth > -FEATURE_BAND) & (depth <= 0)
        assert band.any() and np.all((feature[band] > 0) & (feature[band] <= 1))


def _episode(points, goal):
    """One episode of states s_0 .. s_T through ``points``, shape (1, T + 1, 3) each."""
    achieved = np.asarray(points, dtype=np.float64)[None]
    return achieved, np.broadcast_to(np.asarray(goal, dtype=np.float64), achieved.shape)


def test_avoid_metrics_on_a_path_through_the_zone_and_one_around_it():
    style = Style("avoid", StyleGeometry(zone_center=(0.0, 0.0, 0.15), zone_radius=0.05))
    goal = [-0.1, 0.0, 0.15]
    through = _episode(
        [[0.1, 0, 0.15], [0.05, 0, 0.15], [0.0, 0, 0.15], [-0.05, 0, 0.15], [-0.1, 0, 0.15]], goal
    )
    around = _episode(
        [[0.1, 0, 0.15], [0.06, 0.06, 0.15], [0.0, 0.09, 0.15], [-0.06, 0.06, 0.15], [-0.1, 0, 0.15]], goal
    )
    inside = summarise_style(style, *through)
    assert inside["violation_rate"] == 1.0 and inside["mean_violating_steps"] == 1.0  # only the centre
    assert inside["min_clearance"] == pytest.approx(-0.05)
    outside = summarise_style(style, *around)
    assert outside["violation_rate"] == 0.0 and outside["mean_violating_steps"] == 0.0
    assert outside["min_clearance"] == pytest.approx(np.hypot(0.06, 0.06) - 0.05)
    both = summarise_style(style, *(np.concatenate(p) for p in zip(through, around, strict=True)))
    assert both["violation_rate"] == 0.5 and 0.0 < both["violation_ci95"][0] < 0.5 < both["violation_ci95"][1]


def test_above_metrics_on_an_approach_from_below_and_one_from_above():
    style = Style("above", StyleGeometry(above_margin=0.05, above_radius=0.03))
    goal = [0.1, 0.0, 0.05]
    from_below = _episode([[0.0, 0, 0.2], [0.02, 0, 0.06], [0.06, 0, 0.05], [0.1, 0, 0.05]], goal)
    from_above = _episode([[0.0, 0, 0.2], [0.05, 0, 0.15], [0.1, 0, 0.12], [0.1, 0, 0.05]], goal)
    below = summarise_style(style, *from_below)
    assert below["violation_rate"] == 1.0 and below["mean_violating_steps"] == 2.0
    assert "min_clearance" not in below
    above = summarise_style(style, *from_above)
    assert above["violation_rate"] == 0.0 and above["mean_violating_steps"] == 0.0


@pytest.mark.parametrize("name", STYLES)
def test_a_style_env_draws_only_goals_the_style_can_be_kept_for(name):
    style = Style(name)
    env = make_env(EnvSettings("PandaReach-v3", 5, Stream.EVALUATION, 0, goal_ok=style.goal_ok))
    goals = np.array([env.reset(seed=s)[0]["desired_goal"] for s in range(60)])
    assert style.goal_ok(goals).all()
    again = env.reset(seed=7)[0]["desired_goal"]
    np.testing.assert_array_equal(again, goals[7])  # a reset seed still fixes the goal
    env.close()
    plain = make_env(EnvSettings("PandaReach-v3", 5, Stream.EVALUATION, 0))
    unfiltered = np.array([plain.reset(seed=s)[0]["desired_goal"] for s in range(60)])
    plain.close()
    assert not style.goal_ok(unfiltered).all()  # the filter did something


@pytest.mark.parametrize("name", STYLES)
def test_the_scripted_style_expert_keeps_its_style_and_a_plain_reacher_does_not(name):
    style = Style(name)
    seeds = episode_seeds(Stream.EVALUATION, 11, 48)
    with RolloutRunner("PandaReach-v3", 50, n_envs=8, goal_ok=style.goal_ok) as runner:
        styled = runner.run(Scripted(1.0, style), seeds)
        plain = runner.run(Scripted(1.0), seeds)
    kept = summarise_style(style, styled.achieved_goal, styled.desired_goal)
    assert styled.final_success.mean() >= 0.95 and kept["violation_rate"] <= 0.05
    broken = summarise_style(style, plain.achieved_goal, plain.desired_goal)
    assert plain.final_success.mean() >= 0.95 and broken["violation_rate"] >= 0.3
    if name == "avoid":
        # The arm starts 1.1 cm from the zone, inside the feature's band, and the expert steps out in
        # one step: its mu holds little of the style feature (a waypoint step from there left 0.0109).
        # Stepping out sideways toward the goal, it reaches as soon as the apprentices that learnt the
        # detour (0.77 on run seed 1's demonstration seeds; the version-2 expert, straight out, 0.746).
        assert 0 < style.clearance(EE_START) < FEATURE_BAND
        phi = get_feature_map("reach_avoid")
        styled_mu, plain_mu = (
            estimate_feature_expectations(features_of(ep, phi), 0.95).mu for ep in (styled, plain)
        )
        assert styled_mu[1] < 0.005 and plain_mu[1] > 0.02
        assert styled_mu[0] > 0.77, styled_mu


def test_epic_and_cosine_of_linear_rewards():
    style = Style("avoid")
    phi = get_feature_map("reach_avoid")(*reference_states(style, 4000))
    w_star, _ = style.true_weights(phi.shape[1] - 1)
    assert epic_distance(w_star, w_star, phi) == pytest.approx(0.0, abs=1e-6)
    assert epic_distance(3.0 * w_star, w_star, phi) == pytest.approx(0.0, abs=1e-6)  # scale is invariant
    assert epic_distance(-w_star, w_star, phi) == pytest.approx(1.0, abs=1e-6)
    other = np.array([1.0, 0.0])  # the task reward alone
    assert 0.0 < epic_distance(other, w_star, phi) < 1.0
    assert cosine_similarity(w_star, 2 * w_star) == pytest.approx(1.0)
    assert cosine_similarity(other, w_star) == pytest.approx(1 / np.sqrt(17))  # w* = (1, -4)


def test_reference_states_keep_feasible_goals_only():
    style = Style("above")
    achieved, goals = reference_states(style, 1000)
    assert achieved.shape == goals.shape == (1000, 3) and style.goal_ok(goals).all()


def test_every_style_is_feasible_by_default_and_the_arm_starts_outside_the_zone():
    for name in STYLES:
        assert Style(name).feasibility_problem() is None
    assert Style("avoid").clearance(EE_START) > 0
    with pytest.raises(ValueError, match="unknown style"):
        Style("sideways")


BAD_STYLES = [
    (["--set", 'expert.style="sideways"'], "expert.style"),
    (["--set", 'expert.style="avoid"'], "cannot express"),
    (["--set", 'expert.style="avoid"', "--set", 'features.map="reach_above"'], "cannot express"),
    (
        [
            "--set",
            'expert.style="avoid"',
            "--set",
            'features.map="reach_avoid"',
            "--set",
            "style.zone_radius=0.6",
        ],
        "zone",
    ),
    (
        [
            "--set",
            'expert.style="avoid"',
            "--set",
            'features.map="reach_avoid"',
            "--set",
            "style.zone_center=[0.3, 0.3]",
        ],
        "style.zone_center",
    ),
    (
        [
            "--set",
            'expert.style="above"',
            "--set",
            'features.map="reach_above"',
            "--set",
            "style.above_margin=0.2",
        ],
        "start height",
    ),
    (
        [
            "--set",
            'expert.style="above"',
            "--set",
            'features.map="reach_above"',
            "--set",
            "style.above_goal_z_max=0.001",
        ],
        "no goal",
    ),
]


@pytest.mark.parametrize(("overrides", "message"), BAD_STYLES)
def test_a_bad_style_config_is_one_line_and_exit_2_before_any_training(tmp_path, capsys, overrides, message):
    from tests.conftest import CONFIGS

    run = tmp_path / "run"
    code = main(["pipeline", "--config", str(CONFIGS / "smoke.toml"), "--run-dir", str(run), *overrides])
    err = capsys.readouterr().err.strip()
    assert code == 2 and message in err and len(err.splitlines()) == 1 and "Traceback" not in err
    assert not (run / "expert").exists()


@pytest.fixture(scope="module")
def style_run(tmp_path_factory):
    from tests.conftest import CONFIGS

    run = tmp_path_factory.mktemp("style") / "run"
    assert main(["pipeline", "--config", str(CONFIGS / "smoke_avoid.toml"), "--run-dir", str(run)]) == 0
    return run


def test_a_style_pipeline_scores_the_style_of_every_policy_and_a_task_only_agent(style_run):
    evaluation = json.loads((style_run / "evaluation.json").read_text())
    assert evaluation["style"] == "avoid"
    policies = evaluation["policies"]
    assert policies["task-only"]["kind"] == "task-only"
    for name, entry in policies.items():
        kept = entry["style"]
        assert 0 <= kept["violation_rate"] <= 1 and "min_clearance" in kept, name
    expert = json.loads((style_run / "expert" / "metrics.json").read_text())
    assert expert["w_star"] == [1.0, -4.0] and expert["c_star"] == -1.0  # the smoke config's default cost
    assert policies["expert"]["style"]["violation_rate"] <= 0.1


def test_a_style_history_compares_each_w_with_w_star(style_run):
    history = json.loads((style_run / "irl" / "max-margin" / "history.json").read_text())
    compared = [it["reward_vs_true"] for it in history["iterations"] if it["w"] is not None]
    assert compared and all(-1 <= c["cosine"] <= 1 and 0 <= c["epic"] <= 1 for c in compared)


def test_a_style_report_has_style_columns_figures_and_the_finding(style_run):
    report = (style_run / "report" / "report.md").read_text()
    assert "violation (95% CI)" in report and "min clearance (m)" in report
    assert "reached, style kept (95% CI)" in report  # the style's one number: reached and never broken
    assert "The task-only agent enters the zone in" in report.splitlines()[2]
    for figure in (
        "style.png",
        "reward_vs_true.png",
        "paths.png",
        "reward_true.png",
        "reward_max-margin.png",
    ):
        assert (style_run / "report" / figure).stat().st_size > 1000


def test_a_run_without_irl_methods_scores_the_baselines_as_a_full_run_does(style_run, tmp_path, capsys):
    """`irl.methods = []`: expert, random, BC and task-only scored exactly as beside the IRL methods
    (so a curve may give BC more seeds), the loop's figures of an earlier report removed, the sweep's
    summary of such a seed without methods."""
    from irl.sweep import summarise_seeds
    from tests.conftest import CONFIGS

    run = tmp_path / "run"
    shutil.copytree(style_run, run)
    argv = ["pipeline", "--config", str(CONFIGS / "smoke_avoid.toml"), "--run-dir", str(run)]
    assert main([*argv, "--set", "irl.methods=[]"]) == 0
    assert "learn: no IRL method in [irl] methods" in capsys.readouterr().err
    full = json.loads((style_run / "evaluation.json").read_text())["policies"]
    alone = json.loads((run / "evaluation.json").read_text())["policies"]
    assert set(alone) == {"expert", "random", "bc", "task-only"}
    assert all(alone[name] == full[name] for name in alone)
    report = (run / "report" / "report.md").read_text()
    assert "No IRL method in this run" in report and "IRL mixtures" not in report
    assert sorted(p.name for p in (run / "report").glob("*.png")) == ["paths.png", "reward_true.png"]
    summary = summarise_seeds({0: run}, {0: {"status": "done", "wall_s": 1.0}})
    assert summary["finished"] == 1 and summary["methods"] == {}
    assert set(summary["policies"]) == {"expert", "random", "task-only", "bc"}


def test_an_impossible_goal_filter_is_a_user_error():
    env = make_env(EnvSettings("PandaReach-v3", 5, Stream.EVALUATION, 0, goal_ok=lambda g: False))
    with pytest.raises(UserError, match="no goal"):
        env.reset(seed=0)
    env.close()


def test_a_trained_style_expert_learns_r_star_and_her_relabels_with_it(true_reward_calls):
    from experts.training import AgentSettings, train
    from irl.config import load_config
    from irl.pipeline.wiring import true_reward
    from tests.conftest import CONFIGS

    config = load_config(CONFIGS / "smoke_avoid.toml")
    style = config.run_style
    model, _ = train(
        AgentSettings(algo="td3", **{**TINY, "timesteps": 250}),
        EnvSettings("PandaReach-v3", 50, Stream.EXPERT_TRAIN, 0, true_reward(config), style.goal_ok),
        progress_bar=False,
    )
    assert true_reward_calls == []
    rewards, achieved, desired = sampled_rewards(model)
    np.testing.assert_allclose(rewards, style.true_reward(achieved, desired, REACH_THRESHOLD), atol=1e-5)
    assert np.any(style.feature(achieved, desired) > 0)  # the style cost was there to be seen


def test_a_style_apprentice_sees_only_w_dot_phi_never_r_star_or_the_task_reward(true_reward_calls):
    from experts.training import AgentSettings, train
    from features import LinearReward

    style = Style("avoid")
    phi = get_feature_map("reach_avoid")
    reward = LinearReward.for_apprentice(phi, np.array([0.3, -1.0]))
    model, _ = train(
        AgentSettings(algo="td3", **{**TINY, "timesteps": 250}),
        EnvSettings("PandaReach-v3", 50, Stream.APPRENTICE_TRAIN, 1, reward, style.goal_ok),
        progress_bar=False,
    )
    assert true_reward_calls == []
    rewards, achieved, desired = sampled_rewards(model)
    np.testing.assert_allclose(rewards, reward(achieved, desired), atol=1e-5)
    r_star = style.true_reward(achieved, desired, REACH_THRESHOLD)
    task = -(np.linalg.norm(achieved - desired, axis=-1) >= REACH_THRESHOLD).astype(float)
    assert not np.allclose(rewards, r_star, atol=1e-3) and not np.allclose(rewards, task, atol=1e-3)
