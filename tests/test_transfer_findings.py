"""The sweep report's sentences on transfer over seeds, from the intervals alone."""

from irl.report.sweep_report import goal_findings, transfer_findings


def _stats(iqm, low, high):
    return {"success_rate": {"iqm": iqm, "iqm_ci95": [low, high], "mean": iqm, "mean_ci95": [low, high]}}


def test_a_failed_yardstick_labels_its_condition_learner_limited():
    transfer = {
        "true-reward in PandaReachJoints-v3": _stats(0.5, 0.3, 0.7),
        "max-margin in PandaReachJoints-v3": _stats(0.1, 0.0, 0.2),
        "true-reward in PandaReach-v3": _stats(1.0, 0.98, 1.0),
        "max-margin in PandaReach-v3": _stats(0.95, 0.9, 0.99),
        "projection in PandaReach-v3": _stats(0.2, 0.1, 0.3),
        "fine-tuned/true-reward in PandaReach-v3": _stats(1.0, 1.0, 1.0),
        "fine-tuned/max-margin in PandaReach-v3": _stats(1.0, 1.0, 1.0),
        "task-only in PandaReach-v3": _stats(1.0, 1.0, 1.0),
        "bc (as it is) in PandaReach-v3": _stats(0.4, 0.3, 0.5),
        "max-margin/mixture (as it is) in PandaReach-v3": _stats(0.9, 0.8, 1.0),
    }
    sentences = transfer_findings(transfer)
    assert sentences == [
        "fresh agents in PandaReach-v3: the yardstick reaches 1.000 (0.980-1.000); max-margin 0.950 "
        "(0.900-0.990) is not apart from it; projection 0.200 (0.100-0.300) is below it.",
        "fine-tuned agents in PandaReach-v3: the yardstick reaches 1.000 (1.000-1.000); max-margin 1.000 "
        "(1.000-1.000) is not apart from it.",
        "as they are in PandaReach-v3: BC 0.400 (0.300-0.500); max-margin/mixture 0.900 (0.800-1.000) is "
        "above it.",
        "fresh agents in PandaReachJoints-v3: learner-limited (the yardstick's IQM success 0.500 "
        "(0.300-0.700) is not clearly above 0.9); the recovered rewards' agents there are not read as "
        "their failure.",
    ]


def test_learner_limited_is_a_yardstick_interval_reaching_below_0_9():
    from irl.report.sweep_report import learner_limited

    # Joint control on the reported seeds 10-12 (docs/findings.md): IQM 0.902, interval 0.825-0.945.
    assert learner_limited({"iqm": 0.902, "iqm_ci95": [0.825, 0.945]})
    assert not learner_limited({"iqm": 0.97, "iqm_ci95": [0.92, 1.0]})
    assert learner_limited({"iqm": 0.85, "iqm_ci95": None}) and not learner_limited({"iqm": 0.95})


def _styled(success, violation):
    return {
        "success_rate": {"iqm": success[0], "iqm_ci95": list(success[1:])},
        "violation_rate": {"iqm": violation[0], "iqm_ci95": list(violation[1:])},
    }


def test_a_goal_shift_is_read_against_bc_on_each_side_in_success_and_violation():
    policies = {
        "bc": _styled((0.8, 0.7, 0.9), (0.3, 0.2, 0.4)),
        "bc (seen goals)": _styled((1.0, 1.0, 1.0), (0.01, 0.0, 0.02)),
        "bc (unseen goals)": _styled((0.6, 0.5, 0.7), (0.5, 0.4, 0.6)),
        "projection/mixture (seen goals)": _styled((1.0, 0.99, 1.0), (0.08, 0.04, 0.15)),
        "projection/mixture (unseen goals)": _styled((0.99, 0.95, 1.0), (0.04, 0.01, 0.09)),
        "projection/closest (unseen goals)": _styled((0.65, 0.55, 0.8), (0.7, 0.65, 0.8)),
        "task-only (unseen goals)": _styled((1.0, 1.0, 1.0), (0.47, 0.4, 0.55)),
    }
    assert goal_findings(policies) == [
        "on unseen goals: BC 0.600 (0.500-0.700) (violation 0.500 (0.400-0.600)); projection/mixture 0.990 "
        "(0.950-1.000) is above BC, violation 0.040 (0.010-0.090) better than BC (breaks the style less "
        "often); projection/closest 0.650 (0.550-0.800) is not apart from BC, violation 0.700 (0.650-0.800) "
        "worse than BC (breaks the style more often).",
        "on seen goals: BC 1.000 (1.000-1.000) (violation 0.010 (0.000-0.020)); projection/mixture 1.000 "
        "(0.990-1.000) is not apart from BC, violation 0.080 (0.040-0.150) worse than BC (breaks the style "
        "more often).",
    ]
    assert goal_findings({"bc": policies["bc"]}) == []  # no goal region: nothing to say


def test_agents_are_read_against_the_yardstick_in_violation_too_and_unseen_goals_are_a_condition():
    transfer = {
        "true-reward in PandaReach-v3 (unseen goals)": _styled((1.0, 0.98, 1.0), (0.02, 0.0, 0.05)),
        "max-margin in PandaReach-v3 (unseen goals)": _styled((0.97, 0.9, 1.0), (0.3, 0.2, 0.4)),
        "bc (as it is) in PandaReach-v3 (unseen goals)": _styled((0.6, 0.5, 0.7), (0.5, 0.4, 0.6)),
        "max-margin/mixture (as it is) in PandaReach-v3 (unseen goals)": _styled(
            (0.95, 0.9, 1.0), (0.1, 0.0, 0.2)
        ),
    }
    assert transfer_findings(transfer) == [
        "fresh agents in PandaReach-v3 (unseen goals): the yardstick reaches 1.000 (0.980-1.000) (violation "
        "0.020 (0.000-0.050)); max-margin 0.970 (0.900-1.000) is not apart from it, violation 0.300 "
        "(0.200-0.400) worse than it (breaks the style more often).",
        "as they are in PandaReach-v3 (unseen goals): BC 0.600 (0.500-0.700) (violation 0.500 "
        "(0.400-0.600)); max-margin/mixture 0.950 (0.900-1.000) is above it, violation 0.100 "
        "(0.000-0.200) better than it (breaks the style less often).",
    ]
