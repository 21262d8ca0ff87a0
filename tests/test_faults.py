"""Fault injection: interruption, atomic writes, validation at boundaries, solver and numeric failure,
reproducibility and awkward paths, on the smoke configuration or on synthetic files."""

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import irl.maths.solver
from common.errors import NumericalError, UserError
from common.files import write_json, write_npz
from experts.envs import EnvSettings
from irl.cli import main
from irl.maths.loop import run_irl
from irl.pipeline.history import load_history
from tests.conftest import CONFIGS, ROOT

SMOKE = str(CONFIGS / "smoke.toml")


def _through_features(run, *extra):
    for stage in ("expert", "demos", "features"):
        assert main([stage, "--config", SMOKE, "--run-dir", str(run), *extra]) == 0


@pytest.fixture(scope="module")
def features_run(smoke_features):
    """A smoke run finished up to mu_E (scripted expert: seconds)."""
    return smoke_features


@pytest.fixture(scope="module")
def reference_history(features_run, tmp_path_factory):
    """An uninterrupted projection run: the history every interrupted run must reproduce."""
    run = tmp_path_factory.mktemp("faults") / "reference"
    shutil.copytree(features_run, run)
    assert main(["learn", "--run-dir", str(run), "--method", "projection"]) == 0
    return json.loads((run / "irl/projection/history.json").read_text())


def _copy(features_run, tmp_path, name="run"):
    run = tmp_path / name
    shutil.copytree(features_run, run)
    return run


def _one_line(err):
    """The single error line (progress lines before it are fine), with no traceback."""
    lines = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


# 1. Interruption ----------------------------------------------------------------------------------


# The child runs the real `irl learn`, with training wrapped so that once apprentice 2 is trained (its
# iteration not yet committed) it says so in a marker file and waits: the signal provably lands inside
# iteration 2, however loaded the machine is.
CHILD = """
import sys, time
from pathlib import Path

import irl.pipeline.apprentice_steps as learn
from irl.cli import main

marker, real_train, calls = Path(sys.argv[1]), learn.train, []


def train_then_wait_in_iteration_2(*args, **kwargs):
    trained = real_train(*args, **kwargs)
    calls.append(1)
    if len(calls) == 2:
        marker.write_text("inside iteration 2")
        while True:
            time.sleep(0.1)
    return trained


learn.train = train_then_wait_in_iteration_2
sys.exit(main(sys.argv[2:]))
"""


def _ignore_sigint():
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # as a shell without job control starts a background job


def _interrupt_inside_iteration_2(run, sig, preexec_fn=None):
    """Start `irl learn` in a child, signal it once it is inside iteration 2; return (exit code, stderr)."""
    marker = run.parent / f"{run.name}.marker"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-c", CHILD, str(marker), "learn", "--run-dir", str(run), "--method", "projection"]
    proc = subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE, text=True, preexec_fn=preexec_fn)
    deadline = time.monotonic() + 300
    while not marker.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert marker.exists() and proc.poll() is None, "learn never reached iteration 2"
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    return proc.returncode, err


@pytest.mark.slow
@pytest.mark.parametrize(
    ("sig", "code", "preexec_fn"),
    [
        (signal.SIGINT, 130, None),
        (signal.SIGINT, 130, _ignore_sigint),
        (signal.SIGTERM, 143, None),
        (signal.SIGKILL, -signal.SIGKILL, None),
    ],
    ids=["sigint", "sigint-ignored-by-parent", "sigterm", "sigkill"],
)
def test_killed_learn_resumes_to_the_same_history(
    features_run, reference_history, tmp_path, sig, code, preexec_fn
):
    run = _copy(features_run, tmp_path)
    returncode, err = _interrupt_inside_iteration_2(run, sig, preexec_fn)
    assert returncode == code, err
    if sig != signal.SIGKILL:
        assert "rerun the same command to resume" in err and "Traceback" not in err
    method_dir = run / "irl/projection"
    assert not (method_dir / "history.json").exists()
    assert sorted(p.name for p in method_dir.glob("iter_*")) == ["iter_000", "iter_001"]
    for folder in method_dir.glob("iter_*"):  # finished folders are complete
        assert {"w.json", "mu.json", "metrics.json"} <= {p.name for p in folder.iterdir()}
    assert main(["learn", "--run-dir", str(run), "--method", "projection"]) == 0
    resumed = json.loads((method_dir / "history.json").read_text())
    assert not list(method_dir.glob(".*.tmp")), "leftover temporary folders are cleaned up"
    assert len(resumed["iterations"]) == len(reference_history["iterations"])
    for a, b in zip(resumed["iterations"][1:], reference_history["iterations"][1:], strict=True):
        np.testing.assert_allclose(a["w"], b["w"], atol=1e-6)
        np.testing.assert_allclose(a["mu"], b["mu"], atol=1e-6)


@pytest.mark.slow
def test_a_gap_in_the_iteration_folders_redoes_what_follows(features_run, reference_history, tmp_path):
    run = _copy(features_run, tmp_path)
    assert main(["learn", "--run-dir", str(run), "--method", "projection"]) == 0
    shutil.rmtree(run / "irl/projection/iter_001")
    (run / "irl/projection/history.json").unlink()
    assert main(["learn", "--run-dir", str(run), "--method", "projection"]) == 0
    redone = json.loads((run / "irl/projection/history.json").read_text())
    for a, b in zip(redone["iterations"][1:], reference_history["iterations"][1:], strict=True):
        np.testing.assert_allclose(a["w"], b["w"], atol=1e-6)


# 2. Atomic artifacts -------------------------------------------------------------------------------


def test_a_write_that_dies_midway_keeps_the_previous_artifact(tmp_path, monkeypatch):
    path = tmp_path / "demos.npz"
    write_npz(path, {"a": np.arange(3)})
    good = path.read_bytes()

    def dies_midway(handle, **arrays):
        handle.write(b"PK\x03\x04 half a zip")
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez_compressed", dies_midway)
    with pytest.raises(KeyboardInterrupt):
        write_npz(path, {"a": np.arange(5)})
    assert path.read_bytes() == good
    assert [p.name for p in tmp_path.iterdir()] == ["demos.npz"]


def test_full_disk_is_a_clear_error_and_leaves_nothing(tmp_path, monkeypatch):
    def full(self, *args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr("pathlib.Path.write_text", full)
    with pytest.raises(UserError, match="No space left on device; free some space"):
        write_json(tmp_path / "metrics.json", {"x": 1})
    assert list(tmp_path.iterdir()) == []


# 3. Validation at every boundary -------------------------------------------------------------------


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("feature_map", "reach_rbf_axes", "feature_map = 'reach_rbf_axes' but the config says 'reach_rbf'"),
        ("gamma", 0.99, "gamma = 0.99 but the config says 0.95"),
        ("horizon", 40, "horizon = 40 but the config says 50"),
        ("mu", [0.1, float("nan"), 0.2, 0.3], "mu must hold 4 finite numbers"),
    ],
)
def test_mismatched_expert_features(features_run, tmp_path, capsys, key, value, message):
    run = _copy(features_run, tmp_path)
    data = json.loads((run / "expert_features.json").read_text())
    data[key] = value
    (run / "expert_features.json").write_text(json.dumps(data))
    assert main(["learn", "--run-dir", str(run), "--method", "projection"]) == 2
    assert message in _one_line(capsys.readouterr().err)
    assert not (run / "irl/projection").exists() or not list((run / "irl/projection").glob("iter_*"))


def test_reused_episodes_that_overflow_the_buffer_are_refused_before_any_training(
    features_run, tmp_path, capsys
):
    run = _copy(features_run, tmp_path)
    overrides = ["--set", "apprentice.buffer_size=500", "--set", "apprentice.reuse_episodes=8"]
    overrides += ["--set", "apprentice.demo_episodes=3"]  # 8 + 3 episodes of 50 steps > 500
    assert (
        main(["learn", "--config", SMOKE, "--run-dir", str(run), "--method", "projection", *overrides]) == 2
    )
    assert "demo_episodes = 11 episodes of 50 steps do not fit apprentice.buffer_size = 500" in _one_line(
        capsys.readouterr().err
    )
    assert not (run / "irl/projection").exists()


def test_history_of_another_method_or_out_of_order(reference_history, tmp_path):
    path = tmp_path / "history.json"
    path.write_text(json.dumps(reference_history))
    with pytest.raises(UserError, match="history of 'projection', expected 'max-margin'"):
        load_history(path, "max-margin")
    shuffled = {**reference_history, "iterations": reference_history["iterations"][::-1]}
    path.write_text(json.dumps(shuffled))
    with pytest.raises(UserError, match="not numbered 0, 1, 2"):
        load_history(path, "projection")
    path.write_text("{not json")
    with pytest.raises(UserError, match="not valid JSON"):
        load_history(path, "projection")


def test_model_with_other_spaces_is_refused(tmp_path):
    from experts.envs import make_env
    from experts.seeding import Stream
    from experts.training import AgentSettings, build_model, load_model, save_model, training_env

    settings = AgentSettings("td3", 1, 1e-3, 8, 0.05, 0.95, (8,), 100, 10, "future", 2, "none", 0.0)
    joints = build_model(
        settings, training_env(EnvSettings("PandaReachJoints-v3", 50, Stream.APPRENTICE_TRAIN, 0)), seed=0
    )
    save_model(joints, tmp_path / "joints.zip")
    reach = make_env(EnvSettings("PandaReach-v3", 50, Stream.EVALUATION, 0))
    with pytest.raises(UserError, match="has action_space Box.*retrain it with --force"):
        load_model(tmp_path / "joints.zip", like=reach)
    reach.close()


# 4. Solver and numeric failure ---------------------------------------------------------------------


def test_solver_failure_stops_with_one_line_and_keeps_finished_iterations(
    features_run, tmp_path, capsys, monkeypatch
):
    run = _copy(features_run, tmp_path)
    monkeypatch.setattr(irl.maths.solver, "SOLVER", "MOSEK")  # not installed: cvxpy refuses to solve
    assert main(["learn", "--run-dir", str(run), "--method", "max-margin"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert "max-margin weights: solver MOSEK failed" in line
    assert (run / "irl/max-margin/iter_000/mu.json").is_file()  # the random policy's iteration is kept
    assert not list((run / "irl/max-margin").glob(".*.tmp"))


def test_nan_feature_expectations_of_a_diverged_apprentice():
    finished = []

    def estimate(index):
        mu = np.array([0.1, 0.2]) if index == 0 else np.array([np.nan, 0.3])
        return mu, np.zeros(2)

    with pytest.raises(NumericalError, match="apprentice 1 has non-finite feature expectations"):
        run_irl(
            method="projection",
            mu_expert=np.array([0.9, 0.8]),
            train_apprentice=lambda i, w: {},
            estimate_mu=estimate,
            epsilon=1e-3,
            max_iterations=3,
            on_iteration=finished.append,
        )
    assert [it.index for it in finished] == [0]


def test_nan_reward_weights_stop_the_loop():
    with pytest.raises(ValueError, match="NaN or infinite"):
        run_irl(
            method="max-margin",
            mu_expert=np.array([np.nan, 0.8]),
            train_apprentice=lambda i, w: {},
            estimate_mu=lambda i: (np.zeros(2), np.zeros(2)),
            epsilon=1e-3,
            max_iterations=3,
        )


# 5. Reproducibility --------------------------------------------------------------------------------


@pytest.mark.slow
def test_same_seed_same_demos_mu_and_weights_other_seed_other_goals(
    features_run, reference_history, tmp_path
):
    again = tmp_path / "again"
    _through_features(again)
    with np.load(features_run / "demos.npz") as a, np.load(again / "demos.npz") as b:
        for key in a.files:
            np.testing.assert_array_equal(a[key], b[key])
    mu_a = json.loads((features_run / "expert_features.json").read_text())["mu"]
    assert json.loads((again / "expert_features.json").read_text())["mu"] == mu_a
    assert main(["learn", "--run-dir", str(again), "--method", "projection"]) == 0
    history = json.loads((again / "irl/projection/history.json").read_text())
    for a, b in zip(history["iterations"][1:], reference_history["iterations"][1:], strict=True):
        np.testing.assert_allclose(a["w"], b["w"], atol=1e-6)
    other = tmp_path / "other"
    _through_features(other, "--set", "run.seed=1")
    with np.load(features_run / "demos.npz") as a, np.load(other / "demos.npz") as b:
        assert not np.allclose(a["desired_goal"], b["desired_goal"])


# 6. Paths ------------------------------------------------------------------------------------------


def test_run_dir_below_a_file(tmp_path, capsys):
    (tmp_path / "file").write_text("")
    assert main(["expert", "--config", SMOKE, "--run-dir", str(tmp_path / "file" / "run")]) == 2
    assert "is not a directory" in _one_line(capsys.readouterr().err)


def test_an_artifact_that_cannot_be_written(tmp_path, capsys):
    """A folder where the expert's metrics file must go: the write fails for every user, root included
    (root ignores permission bits), and the error names the file, in one line."""
    blocked = tmp_path / "run" / "expert" / "metrics.json"
    blocked.mkdir(parents=True)
    assert main(["expert", "--config", SMOKE, "--run-dir", str(tmp_path / "run")]) == 2
    err = _one_line(capsys.readouterr().err)
    assert "cannot write" in err and "metrics.json" in err and "choose another --run-dir" in err
    assert not (tmp_path / "run" / "stamps" / "expert.json").exists()
