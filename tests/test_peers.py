"""`irl peers`: GAIL and AIRL from imitation (an optional extra) on the run's demonstrations.

The tests marked ``peers`` need the extra (``make test-peers`` installs it and runs them); the others
run in the default install.
"""

import json
import os
import subprocess
import sys
import tomllib

import numpy as np
import pytest

from experts import adversarial_her
from experts.adversarial import ROUND_STEPS, GoalInputs
from experts.bc import policy_inputs
from experts.envs import EnvSettings, make_env
from experts.policies import Generator
from experts.seeding import Stream
from irl.cli import main
from irl.config import PEER_ROUND_STEPS, SAME_LEARNER_METHODS
from tests.conftest import ROOT

FAST_RUN = (
    "[compute]\nworkers = 1\n[expert]\nalgo = 'scripted'\neval_episodes = 4\n[demos]\nepisodes = 4\n"
    "[evaluate]\nepisodes = 4\n"
)


def _one_line_error(err):
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    return lines[0]


def _hide_imitation(tmp_path):
    """A folder that, first on the path, makes `import imitation` fail as if it were not installed."""
    hidden = tmp_path / "hidden"
    (hidden / "imitation").mkdir(parents=True)
    (hidden / "imitation" / "__init__.py").write_text("raise ImportError('No module named imitation')\n")
    return hidden


def test_the_config_knows_the_generators_round():
    assert PEER_ROUND_STEPS == ROUND_STEPS


def test_the_config_knows_the_same_learner_methods():
    assert SAME_LEARNER_METHODS == adversarial_her.SAME_LEARNER_METHODS


@pytest.mark.parametrize(
    ("setting", "key"),
    [("her_timesteps = 900\nher_round = 1000", "peers.her_timesteps"), ("her_round = 49", "peers.her_round")],
    ids=["budget below one discriminator round", "round shorter than an episode"],
)
def test_a_same_learner_budget_without_an_update_is_one_line_exit_2(
    capsys, tmp_path, write_config, setting, key
):
    config = write_config(f"[peers]\nmethods = ['gail-her']\n{setting}\n")
    run = tmp_path / "run"
    code = main(["peers", "--config", str(config), "--run-dir", str(run)])
    assert code == 2 and key in _one_line_error(capsys.readouterr().err)
    assert not run.exists()


def test_imitation_methods_alone_need_no_same_learner_round(tmp_path, write_config):
    """The same-learner rounds are checked only where a same-learner method trains."""
    config = write_config("[peers]\nmethods = ['gail']\nher_round = 49\n")
    assert main(["configure", "--config", str(config), "--run-dir", str(tmp_path / "run")]) == 0


@pytest.mark.parametrize(
    "budgets", ["[]", "[1000]", "[4096, 2048]", "[4096, 4096]", "[2048.5]", "['many']"], ids=str
)
def test_bad_budgets_are_one_line_exit_2(capsys, tmp_path, write_config, budgets):
    config = write_config(f"[peers]\nbudgets = {budgets}\n")
    code = main(["peers", "--config", str(config), "--run-dir", str(tmp_path / "run")])
    assert code == 2 and "peers.budgets" in _one_line_error(capsys.readouterr().err)


def test_unknown_peer_method_is_one_line_exit_2(capsys, tmp_path, write_config):
    config = write_config("[peers]\nmethods = ['gail', 'sqil']\n")
    code = main(["peers", "--config", str(config), "--run-dir", str(tmp_path / "run")])
    assert code == 2 and "peers.methods" in _one_line_error(capsys.readouterr().err)


def test_peers_before_demos_is_one_line_exit_2(capsys, tmp_path, write_config):
    run = tmp_path / "run"
    code = main(["peers", "--config", str(write_config(FAST_RUN)), "--run-dir", str(run)])
    assert code == 2 and "first" in _one_line_error(capsys.readouterr().err)
    assert not (run / "peers").exists()


def test_peers_without_the_extra_is_one_line_exit_2(tmp_path, write_config):
    """imitation hidden (a package of that name that fails to import comes first on the path): the
    command names the install target and writes nothing."""
    run, config = tmp_path / "run", write_config(FAST_RUN)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(_hide_imitation(tmp_path)), str(ROOT)])}
    cmd = [sys.executable, "-m", "irl.cli"]
    assert main(["expert", "--config", str(config), "--run-dir", str(run)]) == 0  # no peer needed here
    for stage in ("demos", "features"):
        assert main([stage, "--run-dir", str(run)]) == 0
    done = subprocess.run([*cmd, "peers", "--run-dir", run], env=env, capture_output=True, text=True)
    assert done.returncode == 2
    assert "make install-peers" in _one_line_error(done.stderr)
    assert not (run / "peers").exists() and not (run / "stamps" / "peers.json").exists()


@pytest.mark.slow
def test_the_yardstick_alone_needs_no_imitation(tmp_path, write_config):
    """With no adversarial method, `irl peers` trains only the generator's learner on the true reward,
    with imitation hidden."""
    run = tmp_path / "run"
    config = write_config(FAST_RUN + f"[peers]\nmethods = []\nbudgets = [{ROUND_STEPS}]\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(_hide_imitation(tmp_path)), str(ROOT)])}
    cmd = [sys.executable, "-m", "irl.cli"]
    assert subprocess.run([*cmd, "expert", "--config", config, "--run-dir", run], env=env).returncode == 0
    for stage in ("demos", "features", "peers"):
        assert subprocess.run([*cmd, stage, "--run-dir", run], env=env).returncode == 0
    agents = json.loads((run / "peers" / "results.json").read_text())["agents"]
    assert [(a["method"], a["train_env_steps"]) for a in agents] == [("true-reward", ROUND_STEPS)]
    assert (run / "peers" / "true-reward" / f"budget_{ROUND_STEPS}" / "generator.zip").is_file()


def test_nothing_to_train_is_one_line_exit_2(capsys, tmp_path, write_config):
    config = write_config("[peers]\nmethods = []\nyardstick = false\n")
    code = main(["peers", "--config", str(config), "--run-dir", str(tmp_path / "run")])
    assert code == 2 and "nothing to train" in _one_line_error(capsys.readouterr().err)


def test_goal_inputs_flatten_state_then_goal():
    env = GoalInputs(make_env(EnvSettings("PandaReach-v3", 5, Stream.EVALUATION, 0)))
    flat, _ = env.reset(seed=3)
    raw, _ = env.unwrapped.reset(seed=3)  # the same reset, unflattened
    assert env.observation_space.shape == flat.shape == (9,)
    assert env.observation_space.contains(flat)
    np.testing.assert_array_equal(flat, policy_inputs(raw))
    np.testing.assert_array_equal(flat[-3:], raw["desired_goal"])


@pytest.mark.parametrize("algo", ["PPO", "SAC"])
def test_a_saved_generator_plays_as_sb3_predicts(tmp_path, algo):
    """The rollout workers' copy of a PPO or SAC generator acts on the flattened observation exactly as
    SB3's predict does."""
    import stable_baselines3

    env = GoalInputs(make_env(EnvSettings("PandaReach-v3", 5, Stream.EVALUATION, 0)))
    model = getattr(stable_baselines3, algo)("MlpPolicy", env, seed=0)
    model.save(tmp_path / "generator.zip")
    policy = Generator(tmp_path / "generator.zip").build(0)
    obs, _ = env.unwrapped.reset(seed=1)
    batch = {key: np.asarray(value)[None] for key, value in obs.items()}
    expected, _ = model.predict(policy_inputs(obs), deterministic=True)
    np.testing.assert_allclose(policy(batch)[0], np.clip(expected, -1, 1), atol=1e-6)


def test_a_missing_generator_is_a_one_line_error(tmp_path):
    from common.errors import UserError

    with pytest.raises(UserError, match="does not exist"):
        Generator(tmp_path / "none.zip").build(0)


@pytest.mark.peers
def test_demonstrations_become_imitation_trajectories(tmp_path):
    from experts.adversarial import demonstration_trajectories
    from experts.demos import load_demos

    run = tmp_path / "run"
    config = tmp_path / "cfg.toml"
    config.write_text(FAST_RUN)
    assert main(["expert", "--config", str(config), "--run-dir", str(run)]) == 0
    assert main(["demos", "--run-dir", str(run)]) == 0
    demos = load_demos(run / "demos.npz", env_id="PandaReach-v3", horizon=50)
    trajectories = demonstration_trajectories(demos)
    assert len(trajectories) == 4
    for e, trajectory in enumerate(trajectories):
        assert trajectory.obs.shape == (51, 9) and trajectory.acts.shape == (50, 3) and trajectory.terminal
        np.testing.assert_array_equal(trajectory.obs[:, -3:], demos.desired_goal[e])
        np.testing.assert_array_equal(trajectory.acts, demos.action[e])


@pytest.mark.peers
@pytest.mark.slow
def test_peers_on_the_smoke_run(capsys, tmp_path, smoke_config):
    """GAIL and AIRL at two tiny budgets: kept and scored at each, reused when up to date, and shown in
    the report's baselines table."""
    run = tmp_path / "run"
    assert main(["pipeline", "--config", str(smoke_config), "--run-dir", str(run)]) == 0
    budgets = f"peers.budgets=[{ROUND_STEPS}, {2 * ROUND_STEPS}]"
    imitation = "peers.methods=['gail', 'airl']"  # the same-learner ones: the test below
    assert main(["peers", "--run-dir", str(run), "--set", budgets, "--set", imitation]) == 0
    results = json.loads((run / "peers" / "results.json").read_text())
    agents = results["agents"]
    assert [(a["method"], a["budget"]) for a in agents] == [
        (m, b) for m in ("gail", "airl", "true-reward") for b in (ROUND_STEPS, 2 * ROUND_STEPS)
    ]
    for agent in agents:
        assert agent["train_env_steps"] == agent["budget"]
        assert 0.0 <= agent["success_rate"] <= 1.0 and agent["mu_distance"] >= 0.0
        folder = run / "peers" / agent["method"] / f"budget_{agent['budget']}"
        assert (folder / "generator.zip").is_file()
        assert (folder / "airl_reward.pt").is_file() == (agent["method"] == "airl")
    capsys.readouterr()
    assert main(["peers", "--run-dir", str(run)]) == 0
    assert "peers: up to date" in capsys.readouterr().err
    assert main(["report", "--run-dir", str(run)]) == 0
    report = (run / "report" / "report.md").read_text()
    assert report.count("| GAIL (imitation) |") == 2 and report.count("| AIRL (imitation) |") == 2
    assert report.count("| true reward -> PPO (peers' yardstick) |") == 2
    assert "adversarial imitation on the same demonstrations" in report


@pytest.mark.peers
@pytest.mark.parametrize("method", SAME_LEARNER_METHODS)
def test_her_relabels_with_the_discriminators_reward(tmp_path, smoke_config, smoke_features, method):
    """A few hundred steps of each same-learner method with the smoke config's learner and demonstrations:
    every transition the learner is trained on, relabelled by HER or not, carries the discriminator's
    current reward, not the task's."""
    import dataclasses

    import torch

    from experts.adversarial_her import SameLearnerSettings, train_same_learner
    from experts.demos import load_demos
    from irl.config import load_config
    from irl.pipeline.wiring import agent_settings, feature_map_of

    config = load_config(smoke_config)
    feature_map = feature_map_of(config)
    demos = load_demos(smoke_features / "demos.npz", env_id="PandaReach-v3", horizon=50)
    agent = dataclasses.replace(agent_settings(config.apprentice, config.features.gamma), timesteps=400)
    env = EnvSettings("PandaReach-v3", 50, Stream.PEERS_TRAIN, 3)
    model, disc, metrics = train_same_learner(
        SameLearnerSettings(method, 200, 3, 0), agent, env, demos, feature_map
    )
    assert metrics["timesteps"] == 400 and metrics["disc_updates"] == 3 * 2  # rounds after an episode ended
    buffer, true_env = model.replay_buffer, make_env(EnvSettings("PandaReach-v3", 50, Stream.EVALUATION, 0))
    for _ in range(2):  # the reward moves with the discriminator, and the samples with it
        batch = buffer.sample(256)
        achieved = batch.next_observations["achieved_goal"].numpy()
        desired = batch.observations["desired_goal"].numpy()
        rewards = batch.rewards.numpy().ravel()
        np.testing.assert_allclose(rewards, disc.reward(achieved, desired), rtol=1e-5, atol=1e-6)
        true = true_env.unwrapped.compute_reward(achieved, desired, {})
        assert not np.allclose(rewards, true)
        phi, phi_next = adversarial_her.transition_features(
            feature_map, demos.achieved_goal, demos.desired_goal
        )
        disc.update((phi[:64], phi_next[:64]), (phi[:64], phi_next[:64]))
    assert np.ptp(disc.reward(achieved, desired)) > 0  # a reward that tells states apart
    torch.save(disc.state_dict(), tmp_path / "discriminator.pt")
    kept = adversarial_her.Discriminator.load(tmp_path / "discriminator.pt", method, feature_map, 0.95)
    np.testing.assert_array_equal(kept.reward(achieved, desired), disc.reward(achieved, desired))


@pytest.mark.peers
@pytest.mark.slow
def test_same_learner_peers_on_the_smoke_run(capsys, tmp_path, smoke_config):
    """gail-her and airl-her (and their yardstick) on a tiny budget: trained on the apprentices' learner,
    kept with the discriminator, scored, reused when up to date and shown in the report."""
    run = tmp_path / "run"
    assert main(["pipeline", "--config", str(smoke_config), "--run-dir", str(run)]) == 0
    settings = [
        "peers.methods=['gail-her', 'airl-her']",
        "peers.her_timesteps=300",
        "peers.her_round=150",
        "peers.her_disc_updates=2",
    ]
    assert main(["peers", "--run-dir", str(run), *(f"--set={s}" for s in settings)]) == 0
    agents = json.loads((run / "peers" / "results.json").read_text())["agents"]
    assert [a["method"] for a in agents] == ["gail-her", "airl-her", "true-reward-her"]
    for agent in agents:
        assert agent["train_env_steps"] == agent["budget"] == 300
        assert agent["learner"] == "sb3 td3 + HER, every step"
        folder = run / "peers" / agent["method"] / "budget_300"
        assert (folder / "model.zip").is_file()
        assert (folder / "discriminator.pt").is_file() == (agent["method"] != "true-reward-her")
    capsys.readouterr()
    assert main(["peers", "--run-dir", str(run)]) == 0
    assert "peers: up to date" in capsys.readouterr().err
    assert main(["report", "--run-dir", str(run)]) == 0
    report = (run / "report" / "report.md").read_text()
    assert "| GAIL (same learner) |" in report and "| AIRL (same learner) |" in report
    assert "| true reward -> the apprentices' learner (same-learner yardstick) |" in report
    # AIRL's reward trains one more transfer agent; the stage reruns once it appears
    assert main(["transfer", "--run-dir", str(run), "--set", "transfer.envs=['PandaReach-v3']"]) == 0
    transferred = json.loads((run / "transfer" / "results.json").read_text())["agents"]
    assert [a["method"] for a in transferred] == ["max-margin", "projection", "airl-her", "true-reward"]
    assert transferred[2].get("w") is None and transferred[2]["success_rate"] >= 0.0
    (run / "peers" / "airl-her" / "budget_300" / "discriminator.pt").write_bytes(b"not a state dict")
    capsys.readouterr()
    assert main(["transfer", "--run-dir", str(run)]) == 2
    assert "rerun `irl peers --force`" in _one_line_error(capsys.readouterr().err)


@pytest.mark.peers
@pytest.mark.slow
def test_a_sweep_with_peers_reads_them_over_seeds_beside_bc_and_the_irl(capsys, tmp_path, smoke_config):
    """`irl sweep --peers`: each seed of each cell also runs `irl peers`; its methods are policies of the
    summary, and the curve's sentences read them against BC and against each IRL output."""
    run = tmp_path / "sweep"
    args = ["sweep", "--config", str(smoke_config), "--run-dir", str(run), "--seeds", "1", "--peers"]
    args += ["--grid", "demos.episodes=4,8"]
    for setting in ("methods=['gail-her']", "her_timesteps=300", "her_round=150", "her_disc_updates=2"):
        args += ["--set", f"peers.{setting}"]
    assert main(args) == 0
    summary = json.loads((run / "sweep" / "summary.json").read_text())
    for cell in summary["cells"].values():
        assert cell["finished"] == 1, cell["failed"]
        for name in ("gail-her", "true-reward-her"):
            assert cell["policies"][name]["success_rate"]["n"] == 1
    for folder in run.glob("grid/*/seeds/*"):  # each seed's adversarial learners seeded by the seed
        assert (folder / "peers" / "results.json").is_file()
        config = tomllib.loads((folder / "config.toml").read_text())
        assert config["peers"]["seed"] == int(folder.name)
    report = (run / "sweep" / "report" / "index.html").read_text()
    assert "Against the adversarial peers" in report
    capsys.readouterr()
    assert main(args) == 0
    assert capsys.readouterr().err.count("is up to date") == 2
