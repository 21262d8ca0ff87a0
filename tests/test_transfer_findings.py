"""The sweep report's sentences on transfer over seeds, from the intervals alone."""

from irl.report.sweep_report import transfer_findings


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
        "(0.300-0.700) is below 0.9); the recovered rewards' agents there are not read as their failure.",
    ]
