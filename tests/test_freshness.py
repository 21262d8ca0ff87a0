"""Stages are skipped by the content of their inputs, and finished IRL iterations are reused only when
mu_E and the learn parameters are what they were computed from."""

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from irl.cli import main
from tests.conftest import CONFIGS

SMOKE = str(CONFIGS / "smoke.toml")


def _irl(capsys, *args):
    code = main([str(a) for a in args])
    assert code == 0
    return capsys.readouterr().err


@pytest.fixture(scope="module")
def learned_once(smoke_features, tmp_path_factory):
    """A smoke run through `learn --method projection`, as in the reproduction of the stale resume."""
    run = Path(shutil.copytree(smoke_features, tmp_path_factory.mktemp("freshness") / "run"))
    assert main(["learn", "--run-dir", str(run), "--method", "projection"]) == 0
    return run


@pytest.fixture
def learned_run(learned_once, tmp_path):
    return Path(shutil.copytree(learned_once, tmp_path / "run"))


def _history(run):
    return json.loads((run / "irl/projection/history.json").read_text())


def test_new_demonstrations_retrain_every_iteration(learned_run, capsys):
    old = _history(learned_run)
    for stage in ("demos", "features"):
        _irl(capsys, stage, "--run-dir", learned_run, "--set", "demos.episodes=12")
    mu_expert = json.loads((learned_run / "expert_features.json").read_text())["mu"]
    assert not np.allclose(mu_expert, old["mu_expert"])
    err = _irl(capsys, "learn", "--run-dir", learned_run, "--method", "projection")
    assert "resuming" not in err and "iteration 1: training" in err
    new = _history(learned_run)
    assert new["mu_expert"] == mu_expert
    # Every w was chosen for the new mu_E: projection's first step is w^(1) = mu_E - mu^(0).
    first = new["iterations"][1]
    np.testing.assert_allclose(first["w"], np.subtract(mu_expert, new["iterations"][0]["mu"]), atol=1e-9)
    assert not np.allclose(first["w"], old["iterations"][1]["w"])


def test_a_touched_input_with_the_same_content_reruns_nothing(learned_run, capsys):
    later = (learned_run / "irl/projection/history.json").stat().st_mtime_ns + 10**9
    os.utime(learned_run / "expert_features.json", ns=(later, later))  # newer than the history
    err = _irl(capsys, "learn", "--run-dir", learned_run, "--method", "projection")
    assert "learn projection: up to date" in err


def test_changed_content_with_an_older_timestamp_is_still_stale(learned_run, capsys):
    features = learned_run / "expert_features.json"
    data = json.loads(features.read_text())
    data["mu"] = [m * 0.99 for m in data["mu"]]
    before = features.stat().st_mtime_ns - 10**10
    features.write_text(json.dumps(data))
    os.utime(features, ns=(before, before))  # a timestamp that lies: older than the history
    assert "learn projection: stale" in _irl(capsys, "status", "--run-dir", learned_run)
    err = _irl(capsys, "learn", "--run-dir", learned_run, "--method", "projection")
    assert "up to date" not in err and "resuming" not in err
    assert _history(learned_run)["mu_expert"] == data["mu"]


def _states(capsys, run, *sets):
    return dict(line.split(": ", 1) for line in _irl(capsys, "status", "--run-dir", run, *sets).splitlines())


def test_status_reports_each_stage_by_content(learned_run, capsys):
    states = _states(capsys, learned_run)
    assert states["expert"] == states["demos"] == states["features"] == "up to date"
    assert states["learn projection"] == "up to date" and states["learn max-margin"] == "missing"
    with np.load(learned_run / "demos.npz") as data:
        arrays = {k: data[k] for k in data.files}
    arrays["action"] = arrays["action"] * 0.5
    with open(learned_run / "demos.npz", "wb") as handle:
        np.savez_compressed(handle, **arrays)
    states = _states(capsys, learned_run)
    assert states["demos"] == "stale (inputs or outputs changed)"  # its output is not what it wrote
    assert states["features"] == "stale (inputs or outputs changed)"


def test_status_reads_a_changed_setting_before_any_run_records_it(learned_run, capsys):
    """Status (and the sweep, which asks it whether a seed is finished) judges the config as given, not
    the run's recorded parameter files: the stage a --set changes and every stage after it are stale,
    and nothing is written."""
    recorded = {p: p.read_text() for p in (learned_run / "params").iterdir()}
    states = _states(capsys, learned_run, "--set", "demos.episodes=12")
    assert states["expert"] == "up to date"
    assert states["demos"] == "stale (its parameters changed)"
    assert states["features"] == states["learn projection"] == "stale (an earlier stage's parameters changed)"
    assert {p: p.read_text() for p in recorded} == recorded
    assert _states(capsys, learned_run)["demos"] == "up to date"


def test_a_stamp_of_an_older_artifact_layout_is_stale(tmp_path, smoke_config):
    """A run folder made by code that wrote another layout is redone, not read and failed on."""
    import json

    from irl.cli import main

    run = tmp_path / "run"
    assert main(["expert", "--config", str(smoke_config), "--run-dir", str(run)]) == 0
    stamp = run / "stamps" / "expert.json"
    record = json.loads(stamp.read_text())
    record.pop("layout")
    stamp.write_text(json.dumps(record))
    from irl.runner import load_run, stage_status

    config, paths = load_run(run, None, [])
    assert stage_status(config, paths)["expert"] == "stale (written by an older layout of the artifacts)"
    assert main(["expert", "--run-dir", str(run)]) == 0
    assert stage_status(config, paths)["expert"] == "up to date"


def test_apprentices_replay_the_demonstrations_when_asked(smoke_features, tmp_path, capsys):
    """apprentice.demo_episodes = k: the first k demonstrations start every apprentice's buffer (after the
    random episodes for one trained from scratch), the demonstrations become an input of learn, and the
    stamp names the learner with them."""
    run = Path(shutil.copytree(smoke_features, tmp_path / "run"))
    _irl(capsys, "learn", "--run-dir", run, "--method", "projection", "--set", "apprentice.demo_episodes=3")
    metrics = [json.loads((run / f"irl/projection/iter_00{i}/metrics.json").read_text()) for i in (1, 2)]
    scratch, warm = metrics
    assert scratch["warm_start_from"] is None and scratch["reused_transitions"] == (8 + 3) * 50  # 8 random
    assert warm["warm_start_from"] == 1 and warm["reused_transitions"] == 3 * 50
    stamp = json.loads((run / "stamps/learn-projection.json").read_text())
    assert "demos.npz" in stamp["inputs"] and stamp["learner"].endswith(", 3 demonstrations in each buffer")


def test_a_transferred_agent_is_kept_across_settings_only_the_loop_reads():
    """Demonstrations in the apprentices' buffers change no transferred agent, so its key is the same;
    a setting its own learner reads (the networks) is a new agent."""
    from irl.config import load_config
    from irl.pipeline.transfer import _Agent, _agent_key

    def key(*overrides):
        config = load_config(CONFIGS / "reach_avoid.toml", list(overrides))
        return _agent_key(config, _Agent("true-reward", np.array([1.0, 0.0])), "PandaReach-v3", None)

    assert key("apprentice.demo_episodes=0") == key("apprentice.demo_episodes=100")
    assert key("apprentice.extend_rounds=3", "apprentice.warm_start_from=nearest-of-best") == key()
    assert key("apprentice.net_arch=[32, 32]") != key()


def test_joint_controls_own_learner_is_a_new_agent_there_only():
    """[transfer] joint_ keys change the agents of joint control alone; set to the learner the other
    keys give anyway, they change none."""
    from irl.config import load_config
    from irl.pipeline.transfer import _Agent, _agent_key

    def key(env_id, *overrides):  # reach_avoid: algo tqc, net_arch [256, 256]; its joint_ keys unset here
        unset = [
            "transfer.joint_net_arch=[]",
            "transfer.joint_gradient_steps=-1",
            "transfer.joint_reward_scale=1",
            "transfer.joint_target_entropy_per_dim=-1",
            "transfer.joint_initial_entropy_coef=-1",
            "transfer.joint_hold_margin=0",
        ]
        config = load_config(CONFIGS / "reach_avoid.toml", [*unset, *overrides])
        return _agent_key(config, _Agent("true-reward", np.array([1.0, 0.0])), env_id, None)

    joints = "PandaReachJoints-v3"
    assert key("PandaReach-v3", "transfer.joint_algo=sac") == key("PandaReach-v3")
    assert key(joints, "transfer.joint_algo=sac") != key(joints)
    assert key(joints, "transfer.joint_gradient_steps=16") != key(joints)
    assert key(joints, "transfer.joint_algo=tqc", "transfer.joint_net_arch=[256, 256]") == key(joints)
    assert key(joints, "transfer.joint_reward_scale=10") != key(joints)
    assert key("PandaReach-v3", "transfer.joint_reward_scale=10") == key("PandaReach-v3")
    assert key(joints, "transfer.joint_target_entropy_per_dim=-2") != key(joints)
    assert key("PandaReach-v3", "transfer.joint_target_entropy_per_dim=-2") == key("PandaReach-v3")
    assert key(joints, "transfer.joint_initial_entropy_coef=0.1") != key(joints)
    assert key("PandaReach-v3", "transfer.joint_initial_entropy_coef=0.1") == key("PandaReach-v3")
    assert key(joints, "transfer.joint_hold_margin=0.05") != key(joints)  # reach_avoid holds in joint control
    assert key("PandaReach-v3", "transfer.joint_hold_margin=0.05") == key("PandaReach-v3")


def test_a_trained_experts_checks_are_a_line_of_its_parameters_on_any_worker_count():
    """Since its checks stopped reseeding the learner, a trained expert checked in its own process (one
    rollout worker) learns otherwise: run folders of a trained expert with checks retrain it, on any
    worker count, so that [compute] still never reruns a stage; a scripted expert, or one without
    checks, is not stale."""
    from irl.config import load_config
    from irl.stages import STAGES

    expert = next(stage for stage in STAGES if stage.name == "expert")

    def params(*overrides):
        return expert.parameters(load_config(CONFIGS / "reach.toml", list(overrides)))

    line = "\n# checks leave the learner's random state alone\n"
    assert params("compute.workers=1").endswith(line)
    assert params("compute.workers=1") == params("compute.workers=2")
    assert line not in params("expert.check_every=0")
    assert line not in params("expert.algo=scripted")


def test_a_new_scripted_controller_makes_the_expert_and_what_follows_stale(learned_run, capsys, monkeypatch):
    """The stamps digest configs and files; a scripted controller is code, so its version is a line of
    the expert stage's parameter file (versions above 1 only: older run folders stay up to date)."""
    from experts.scripted_versions import SCRIPTED_VERSIONS
    from features.styles import STYLES

    assert set(SCRIPTED_VERSIONS) == set(STYLES)
    assert _states(capsys, learned_run)["expert"] == "up to date"
    monkeypatch.setitem(SCRIPTED_VERSIONS, "none", 2)  # the smoke config's plain scripted reacher
    states = _states(capsys, learned_run)
    assert states["expert"] == "stale (its parameters changed)"
    assert states["demos"] == states["learn projection"] == "stale (an earlier stage's parameters changed)"
    _irl(capsys, "expert", "--run-dir", learned_run)
    params = (learned_run / "params/expert.toml").read_text()
    assert params.endswith("\n# scripted none controller, version 2\n")
    assert _states(capsys, learned_run)["expert"] == "up to date"
