"""The report's baselines and transfer section, from hand-written evaluation and transfer records."""

from irl.pipeline.schemas import EvaluationRecord, PeerResults, Scores, StyleScores, TransferResults
from irl.report.baselines import BC_CANNOT_ACT, baseline_finding, baseline_rows


def _entry(success: float, violation: float, **extra) -> Scores:
    style = StyleScores("avoid", violation, [violation / 2, violation + 0.05], mean_violating_steps=1.0)
    return Scores(success, [success - 0.05, success], -10.0, [-11.0, -9.0], 200, style=style, **extra)


EVALUATION = EvaluationRecord(
    episodes=200,
    seed=0,
    mu_expert_demos=[],
    components=[],
    style="avoid",
    policies={
        "expert": _entry(1.0, 0.01, train_env_steps=0),
        "bc": _entry(0.99, 0.07, kind="bc", train_epochs=181, train_wall_s=2.1),
        "max-margin/mixture": _entry(0.95, 0.12, train_env_steps=29000),
    },
    wall_s=0.0,
)
TRANSFER = TransferResults(
    envs=["PandaReach-v3", "PandaReachJoints-v3"],
    timesteps=30000,
    reward="mean",
    agents=(
        _entry(0.98, 0.13, method="max-margin", env_id="PandaReach-v3", timesteps=30000),
        _entry(0.69, 0.01, method="true-reward", env_id="PandaReach-v3", timesteps=30000),
        _entry(0.40, 0.20, method="max-margin", env_id="PandaReachJoints-v3", timesteps=30000),
    ),
)


def test_rows_name_the_yardstick_and_say_why_bc_has_no_numbers_in_joint_control():
    rows = baseline_rows(EVALUATION, TRANSFER, ["max-margin"], "PandaReach-v3")
    labels = [(row[0], row[1]) for row in rows]
    assert labels == [
        ("expert", "PandaReach-v3"),
        ("bc", "PandaReach-v3"),
        ("max-margin/mixture", "PandaReach-v3"),
        ("max-margin reward -> fresh agent", "PandaReach-v3"),
        ("true reward -> fresh agent (yardstick)", "PandaReach-v3"),
        ("bc", "PandaReachJoints-v3"),
        ("max-margin reward -> fresh agent", "PandaReachJoints-v3"),
    ]
    assert rows[4][3:] == ["0.690 (0.640-0.690)", "0.010 (0.005-0.060)", "n/a", "30000 env steps"]
    assert rows[5][3] == BC_CANNOT_ACT


def test_the_finding_gives_success_and_violation_and_keeps_the_yardstick_apart():
    text = baseline_finding(EVALUATION, TRANSFER, ["max-margin"], "PandaReach-v3")
    assert text.startswith(
        "Success / style violation in PandaReach-v3: behaviour cloning 0.99 (0.94-0.99) / 0.07"
    )
    assert "the IRL mixtures max-margin 0.95 (0.90-0.95) / 0.12" in text
    recovered, yardstick = text.split("; the same learner on the true reward: ")
    assert (
        "max-margin in PandaReach-v3 0.98 (0.93-0.98) / 0.13" in recovered and "true-reward" not in recovered
    )
    assert "where BC cannot act at all" in recovered
    assert yardstick == "in PandaReach-v3 0.69 (0.64-0.69) / 0.01."


PEERS = PeerResults(
    budgets=[20480, 81920],
    demo_episodes=100,
    generator="ppo",
    agents=tuple(
        _entry(rate, 0.3, method=m, budget=b, train_env_steps=b, train_wall_s=b / 100)
        for m, rate in (("gail", 0.2), ("airl", 0.1), ("true-reward", 0.5))
        for b in (20480, 81920)
    )
    + tuple(
        _entry(rate, 0.3, method=m, budget=20000, train_env_steps=20000, train_wall_s=90.0)
        for m, rate in (("gail-her", 0.9), ("airl-her", 0.8), ("true-reward-her", 1.0))
    ),
)


def test_gail_and_airl_get_a_row_per_budget_in_the_run_env_and_a_clause_in_the_finding():
    rows = baseline_rows(EVALUATION, None, ["max-margin"], "PandaReach-v3", PEERS)
    yardstick = "true reward -> PPO (peers' yardstick)"
    same_learner = ["GAIL (same learner)", "AIRL (same learner)"]
    same_yardstick = "true reward -> the apprentices' learner (same-learner yardstick)"
    assert [row[0] for row in rows[3:]] == ["GAIL (imitation)"] * 2 + ["AIRL (imitation)"] * 2 + [
        yardstick
    ] * 2 + [*same_learner, same_yardstick]
    assert rows[-1][-1] == "20000 env steps (90 s)"
    assert rows[3][1:] == [
        "PandaReach-v3",
        "all",
        "0.200 (0.150-0.200)",
        "0.300 (0.150-0.350)",
        "n/a",
        "20480 env steps (205 s)",
    ]
    text = baseline_finding(EVALUATION, None, ["max-margin"], "PandaReach-v3", PEERS)
    clause = "adversarial imitation on the same demonstrations: GAIL (imitation) 0.20 (0.15-0.20) / 0.30"
    assert f"{clause} after 20480 env steps, GAIL" in text
    assert "AIRL (imitation) 0.10 (0.05-0.10) / 0.30 after 81920 env steps, GAIL (same learner)" in text
    assert "AIRL (same learner) 0.80 (0.75-0.80) / 0.30 after 20000 env steps; their learners on the" in text
    assert f"{yardstick} 0.50 (0.45-0.50) / 0.30 after 81920 env steps, {same_yardstick}" in text
    assert text.endswith(f"{same_yardstick} 1.00 (0.95-1.00) / 0.30 after 20000 env steps.")
