"""Behaviour cloning: it fits the scripted expert's actions, stops early on held-out episodes, and acts."""

import dataclasses

import numpy as np
import pytest

from common.errors import UserError
from common.files import write_npz
from experts.bc import BCSettings, ClonedPolicy, fit_bc
from experts.policies import Cloned, Scripted
from experts.rollouts import RolloutRunner
from experts.seeding import Stream, episode_seeds
from irl.cli import main

SETTINGS = BCSettings(
    net_arch=(64, 64),
    learning_rate=3e-3,
    batch_size=128,
    epochs=150,
    patience=10,
    validation_fraction=0.25,
    seed=0,
)


@pytest.fixture(scope="module")
def demos():
    with RolloutRunner("PandaReach-v3", 50) as runner:
        return runner.run(Scripted(), episode_seeds(Stream.DEMOS, 0, 40))


def test_a_clone_of_the_scripted_reacher_reaches_on_goals_it_never_saw(demos, tmp_path):
    arrays, record = fit_bc(demos, SETTINGS)
    assert record["train_episodes"] == 30 and record["val_episodes"] == 10  # whole episodes held out
    assert record["train_transitions"] == 30 * 50 and 1 <= record["best_epoch"] <= record["epochs"] <= 150
    assert record["val_loss"] < 0.05  # mean squared action error, actions in [-1, 1]
    write_npz(tmp_path / "policy.npz", arrays)
    with RolloutRunner("PandaReach-v3", 50) as runner:
        played = runner.run(Cloned(tmp_path / "policy.npz"), episode_seeds(Stream.EVALUATION, 0, 16))
    assert played.final_success.mean() >= 0.8


def test_fitting_is_reproducible_and_the_numpy_policy_matches_its_inputs(demos):
    a, record_a = fit_bc(demos, SETTINGS)
    b, record_b = fit_bc(demos, SETTINGS)
    assert record_a["epochs"] == record_b["epochs"]
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    policy = ClonedPolicy(a)
    obs = {key: getattr(demos, key)[:4, 0] for key in ("observation", "achieved_goal", "desired_goal")}
    actions = policy(obs)
    assert actions.shape == (4, 3) and np.all(np.abs(actions) <= 1)


def test_patience_ends_training_before_the_epoch_budget(demos):
    _, record = fit_bc(demos, dataclasses.replace(SETTINGS, epochs=5000, patience=3))
    assert record["epochs"] < 5000 and record["epochs"] - record["best_epoch"] == 3


def test_a_damaged_policy_file_is_a_user_error(tmp_path):
    (tmp_path / "policy.npz").write_bytes(b"not a zip")
    with pytest.raises(UserError, match="rerun `irl bc --force`"):
        ClonedPolicy.load(tmp_path / "policy.npz")


def test_bc_without_demonstrations_is_one_line_and_exit_2(smoke_config, tmp_path, capsys):
    assert main(["expert", "--config", str(smoke_config), "--run-dir", str(tmp_path / "run")]) == 0
    capsys.readouterr()
    assert main(["bc", "--run-dir", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "demos" in err and "irl demos" in err
    assert not (tmp_path / "run" / "bc").exists()


@pytest.mark.parametrize("episodes", [1, 2])
def test_too_few_episodes_to_hold_one_out_train_on_all_for_the_epoch_budget(demos, episodes):
    settings = dataclasses.replace(SETTINGS, epochs=40, validation_fraction=0.2)
    arrays, record = fit_bc(demos.take(slice(episodes)), settings)
    assert record["train_episodes"] == episodes and record["val_episodes"] == 0
    assert record["epochs"] == record["best_epoch"] == 40 and record["val_loss"] is None
    assert np.isfinite(record["train_loss"]) and record["train_loss"] < 0.05  # it fits what it saw
    again, _ = fit_bc(demos.take(slice(episodes)), settings)
    for key in arrays:
        np.testing.assert_array_equal(arrays[key], again[key])


def test_three_episodes_hold_one_out_as_before(demos):
    _, record = fit_bc(demos.take(slice(3)), dataclasses.replace(SETTINGS, validation_fraction=0.2))
    assert (record["train_episodes"], record["val_episodes"]) == (2, 1) and record["val_loss"] is not None
