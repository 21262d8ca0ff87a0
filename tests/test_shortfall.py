"""Each apprentice's shortfall against the expert under its own w: measured, recorded in the history,
flagged where noise and the early-stop gap do not explain it, and shown in the report."""

import json

import numpy as np
import pytest

from irl.maths.shortfall import shortfall
from irl.pipeline.history import load_history


def test_the_shortfall_is_along_the_unit_w_with_both_estimates_noise():
    found = shortfall(
        np.array([3.0, 4.0]),
        np.array([0.8, 0.1]),
        np.array([0.03, 0.0]),
        np.array([0.5, 0.1]),
        np.array([0.04, 0.0]),
    )
    assert found.value == pytest.approx(0.6 * 0.3) and found.stderr == pytest.approx(0.6 * 0.05)
    assert found.exceeds(0.1) and not found.exceeds(0.13)  # 0.18 against 0.1 + 2 x 0.03 = 0.16, and 0.19
    better = shortfall(
        np.array([1.0, 0.0]), np.array([0.5, 0.0]), np.zeros(2), np.array([0.6, 0.0]), np.zeros(2)
    )
    assert better.value == pytest.approx(-0.1) and not better.exceeds(
        0.0
    )  # beating the expert is no shortfall


def test_an_apprentice_given_far_too_few_steps_is_flagged_in_history_and_report(smoke_run):
    """The smoke config trains apprentices for 300 env steps: they reach no goal, so under their own w they
    fall short of the scripted expert by far more than noise and the early-stop gap."""
    for method in ("max-margin", "projection"):
        history = load_history(smoke_run / f"irl/{method}/history.json", method)
        assert history.shortfall_tolerance == 0.1  # [apprentice] stop_gap of the smoke config
        for it in history.apprentices:
            assert it.shortfall is not None and it.shortfall_stderr is not None and it.shortfall_stderr > 0
        assert history.short_of_their_w == [1, 2]
        assert history.largest_shortfall == max(it.shortfall for it in history.apprentices)
    markdown = (smoke_run / "report/report.md").read_text()
    assert "The RL step, not the IRL, is the limit at max-margin apprentice(s) 1, 2" in markdown
    assert (
        "| method | apprentice | env steps (rounds more) | w . (mu_E - mu) (2 se) | beyond noise "
        "| beyond noise and stop_gap |" in markdown
    )
    assert (smoke_run / "report/shortfall.png").is_file()


def test_the_sweep_record_carries_each_methods_largest_shortfall(smoke_run):
    from irl.sweep import _seed_record

    record = _seed_record(smoke_run, {"status": "done", "wall_s": 1.0})
    history = json.loads((smoke_run / "irl/projection/history.json").read_text())
    largest = max(it["shortfall"] for it in history["iterations"][1:])
    assert record["methods"]["projection"]["largest_shortfall"] == largest
    assert record["methods"]["projection"]["short_of_their_w"] == 2


@pytest.mark.slow
def test_the_default_runs_converged_apprentices_meet_their_w(tmp_path):
    """configs/reach.toml through its learn stage (a TD3 + HER expert, 100 demonstrations): the loop
    converges and no apprentice falls short of its w beyond noise and the early-stop gap."""
    from irl.cli import main
    from tests.conftest import CONFIGS

    run = tmp_path / "run"
    for stage in ("expert", "demos", "features", "learn"):
        assert main([stage, "--config", str(CONFIGS / "reach.toml"), "--run-dir", str(run)]) == 0
    for method in ("max-margin", "projection"):
        history = load_history(run / f"irl/{method}/history.json", method)
        assert history.stop_reason == "converged"
        assert history.short_of_their_w == [] and history.largest_shortfall is not None


def test_the_sentence_tells_a_shortfall_within_the_gap_from_none_and_from_one_beyond_it(smoke_run):
    import dataclasses

    from irl.report.shortfall import shortfall_finding

    history = load_history(smoke_run / "irl/projection/history.json", "projection")

    def with_shortfalls(*values):
        its = [history.iterations[0]] + [
            dataclasses.replace(it, shortfall=v, shortfall_stderr=0.01)
            for it, v in zip(history.apprentices, values, strict=True)
        ]
        return {"projection": dataclasses.replace(history, iterations=tuple(its))}

    met = shortfall_finding(with_shortfalls(-0.02, 0.01))
    assert met.startswith("Every apprentice is within noise of the expert under its own w")
    inside = shortfall_finding(with_shortfalls(0.05, 0.01))  # beyond 2 se, inside stop_gap 0.1
    assert "but 1 fall short beyond noise alone (up to 0.0500)" in inside
    beyond = shortfall_finding(with_shortfalls(0.05, 0.3))
    assert beyond.startswith(
        "The RL step, not the IRL, is the limit at projection apprentice(s) 2 (up to 0.3000)"
    )


@pytest.mark.parametrize(("stop_gap", "rounds"), [(0.1, 2), (10.0, 0)])
def test_an_apprentice_short_of_its_w_trains_more_rounds_until_it_is_not(
    smoke_features, tmp_path, capsys, stop_gap, rounds
):
    """apprentice.extend_rounds: the smoke apprentices (300 env steps) stay short of the expert, so each
    gets every round of warm_start_timesteps more, counted in its env steps; under a gap too wide to
    miss, one check finds it within and none is trained."""
    from irl.cli import main
    from tests.conftest import own_copy

    run = own_copy(smoke_features, tmp_path)
    args = ["learn", "--run-dir", str(run), "--method", "projection", "--set", "apprentice.extend_rounds=2"]
    args += ["--set", "irl.max_iterations=1"]  # one apprentice, from scratch: enough, and half the time
    assert main([*args, "--set", f"apprentice.stop_gap={stop_gap}"]) == 0
    log = capsys.readouterr().err
    history = load_history(run / "irl/projection/history.json", "projection")
    (it,) = history.apprentices
    assert it.metrics["extend_rounds"] == rounds and len(it.metrics["check_shortfalls"]) == rounds + 1
    budget = 300 + 200 * rounds  # the smoke budgets: 300 from scratch, 200 a round; a gap of 10 stops early
    assert it.metrics["timesteps"] == budget if rounds else it.metrics["timesteps"] <= budget
    assert log.count("round 2 of 2 more") == (1 if rounds else 0)
