"""The quick benchmark runs end to end and writes its table; its figures are not asserted (noisy)."""

import json

import pytest

from irl.cli import main


@pytest.mark.slow
def test_quick_bench_writes_every_section(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--quick", "--out", str(out)]) == 0
    results = json.loads(out.read_text())
    assert results["mode"] == "quick"
    rollouts = results["rollouts"]
    assert rollouts["estimator_steps_per_s"] > 0 and rollouts["workers"] == 2
    assert rollouts["ceiling_steps_per_s"] > 0 and rollouts["estimator_of_ceiling"] > 0
    stages = results["pipeline"]["stages"]
    assert list(stages)[:4] == ["expert", "task-only", "demos", "features"] and "evaluate" in stages
    # The evaluate stage plays episodes (8 policies of the smoke run): its env steps are counted.
    assert stages["evaluate"]["env_steps"] > 0 and stages["features"]["env_steps"] == 0
    assert [e["algo"] for e in results["expert"]] == ["td3", "ddpg"]
    assert all(e["curve"] for e in results["expert"])
    assert {"from_scratch", "project"} <= set(results["irl"])
    assert results["strategy"] == "20 random episodes reused + warm start + early stop at gap 0.1"
    table = capsys.readouterr().out
    assert (
        table.startswith("measure")
        and "rollouts (env steps/s)" in table
        and "warm start + early stop" in table
        and "pipeline: evaluate" in table
    )


def test_full_bench_needs_a_finished_features_stage(tmp_path, capsys):
    assert main(["bench", "--run-dir", str(tmp_path / "missing"), "--out", str(tmp_path / "b.json")]) == 2
    assert "pass --config" in capsys.readouterr().err
