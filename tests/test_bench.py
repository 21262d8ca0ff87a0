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
    training = results["training"]
    assert training["gradient_step_ms"] > 0 and training["plain_torch_step_ms"] > 0
    assert 0 < training["her_share_of_step"] < 1 and training["step_of_ceiling"] > 0
    learners = results["learners"]
    assert learners[0]["learner"] == "sb3 td3 + HER, every step" and learners[0]["of_baseline"] == 1.0
    assert "sbx td3 + HER, 4 gradient steps every 4 env steps" in {row["learner"] for row in learners}
    assert all(row["env_steps_per_s"] > 0 and row["rounds"] == 2 for row in learners)
    assert [e["algo"] for e in results["expert"]] == ["td3", "ddpg"]
    assert all(e["curve"] for e in results["expert"])
    assert {"from_scratch", "project"} <= set(results["irl"])
    assert results["strategy"] == "20 random episodes reused + warm start + early stop at gap 0.1"
    table = capsys.readouterr().out
    assert (
        table.startswith("measure")
        and "rollouts (env steps/s)" in table
        and "training: one gradient step (ms)" in table
        and "training: learner (env steps/s)" in table
        and "warm start + early stop" in table
        and "pipeline: evaluate" in table
    )


def test_full_bench_needs_a_finished_features_stage(tmp_path, capsys):
    assert main(["bench", "--run-dir", str(tmp_path / "missing"), "--out", str(tmp_path / "b.json")]) == 2
    assert "pass --config" in capsys.readouterr().err


def test_the_plain_td3_ceiling_is_a_real_update():
    """Critics learn every step, the actor every second one, and targets follow by tau."""
    import torch

    from experts.ceiling import PlainTD3
    from experts.training import AgentSettings
    from tests.conftest import TINY

    td3 = PlainTD3(AgentSettings(algo="td3", **TINY), obs_dim=12, act_dim=3)
    batch = td3.random_batch(torch.Generator().manual_seed(0))

    def weights(net):
        return torch.cat([p.detach().flatten().clone() for p in net.parameters()])

    actor, critics, target = weights(td3.actor), weights(td3.critics), weights(td3.critics_target)
    td3.step(batch)
    assert not torch.equal(weights(td3.critics), critics) and torch.equal(weights(td3.actor), actor)
    assert torch.equal(weights(td3.critics_target), target)
    td3.step(batch)
    assert not torch.equal(weights(td3.actor), actor)
    moved = weights(td3.critics_target) - target
    assert torch.allclose(moved, TINY["tau"] * (weights(td3.critics) - target), atol=1e-6)
