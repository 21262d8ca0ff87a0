"""The command line: one-line errors with exit code 2, skipping finished stages, --force."""

import os
import subprocess
import sys

import numpy as np
import pytest

from common.errors import first_line
from irl.cli import main
from tests.conftest import ROOT

#: One rollout process: a 4-episode stage does not repay starting workers (torch and the simulator each).
FAST_EXPERT = (
    "[compute]\nworkers = 1\n[expert]\nalgo = 'scripted'\neval_episodes = 4\n[demos]\nepisodes = 4\n"
)


def _irl(capsys, *args):
    code = main([str(a) for a in args])
    err = capsys.readouterr().err
    return code, err


def _one_line_error(err):
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    return lines[0]


@pytest.mark.parametrize(
    ("config", "message"),
    [
        ("[expert]\nalgo = 'ppo'", "expert.algo = 'ppo' is invalid"),
        ("[run]\nenv_id = 'PandaFly-v9'", "run.env_id = 'PandaFly-v9' is invalid"),
        ("[expert]\ntimesteps = 0", "expert.timesteps = 0 is invalid"),
        ("[expert]\ntimesteps = -100", "expert.timesteps = -100 is invalid"),
    ],
)
def test_config_mistakes_are_one_line_exit_2(capsys, tmp_path, write_config, config, message):
    code, err = _irl(capsys, "expert", "--config", write_config(config), "--run-dir", tmp_path / "run")
    assert code == 2 and message in _one_line_error(err)
    assert not (tmp_path / "run" / "expert").exists()


def test_a_wrapped_library_error_is_cut_to_its_first_line():
    assert first_line(OSError("no space left\n  at line 2")) == "no space left"
    assert first_line(RuntimeError()) == "RuntimeError"  # a message-less error still says something


def test_missing_config_file(capsys, tmp_path):
    code, err = _irl(capsys, "expert", "--config", tmp_path / "nope.toml", "--run-dir", tmp_path / "run")
    assert code == 2 and "does not exist" in _one_line_error(err)


def test_run_dir_without_config(capsys, tmp_path):
    code, err = _irl(capsys, "demos", "--run-dir", tmp_path / "run")
    assert code == 2 and "pass --config" in _one_line_error(err)


def test_run_dir_that_is_a_file(capsys, tmp_path, smoke_config):
    (tmp_path / "run").write_text("")
    code, err = _irl(capsys, "expert", "--config", smoke_config, "--run-dir", tmp_path / "run")
    assert code == 2 and "is a file" in _one_line_error(err)


def test_missing_earlier_stage(capsys, tmp_path, smoke_config):
    """The error names the first stage, in pipeline order, whose output is missing."""
    code, err = _irl(capsys, "features", "--config", smoke_config, "--run-dir", tmp_path / "run")
    assert code == 2 and "run `irl expert` first" in _one_line_error(err)
    code, err = _irl(capsys, "report", "--run-dir", tmp_path / "run")
    assert code == 2 and "run `irl expert` first" in _one_line_error(err)


def test_stages_skip_when_up_to_date_and_force_reruns(capsys, tmp_path, write_config):
    run, config = tmp_path / "run", write_config(FAST_EXPERT)
    assert _irl(capsys, "expert", "--config", config, "--run-dir", run)[0] == 0
    metrics = run / "expert" / "metrics.json"
    first = metrics.stat().st_mtime_ns
    code, err = _irl(capsys, "expert", "--run-dir", run)
    assert code == 0 and "expert: up to date" in err and metrics.stat().st_mtime_ns == first
    code, err = _irl(capsys, "expert", "--run-dir", run, "--force")
    assert code == 0 and "up to date" not in err and metrics.stat().st_mtime_ns > first
    assert _irl(capsys, "demos", "--run-dir", run)[0] == 0
    demos_time = (run / "demos.npz").stat().st_mtime_ns
    code, err = _irl(capsys, "demos", "--run-dir", run)
    assert "demos: up to date" in err and (run / "demos.npz").stat().st_mtime_ns == demos_time
    # Changing a stage's parameters reruns it; --episodes is a shortcut for --set demos.episodes=.
    code, err = _irl(capsys, "demos", "--run-dir", run, "--episodes", "3")
    assert code == 0 and "3 episodes" in err
    with np.load(run / "demos.npz") as data:
        assert data["action"].shape == (3, 50, 3)


def test_corrupt_demos_give_exit_2_through_the_console_script(tmp_path, write_config):
    run, config = tmp_path / "run dir ü", write_config(FAST_EXPERT)  # spaces and unicode in the path
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "irl.cli"]
    assert subprocess.run([*cmd, "demos", "--config", config, "--run-dir", run], env=env).returncode == 2
    assert subprocess.run([*cmd, "expert", "--run-dir", run], env=env, capture_output=True).returncode == 0
    assert subprocess.run([*cmd, "demos", "--run-dir", run], env=env, capture_output=True).returncode == 0
    (run / "demos.npz").write_bytes((run / "demos.npz").read_bytes()[:200])
    done = subprocess.run([*cmd, "features", "--run-dir", run], env=env, capture_output=True, text=True)
    assert done.returncode == 2
    assert "not a readable .npz" in _one_line_error(done.stderr)
    assert not (run / "expert_features.json").exists()
