"""`irl sweep` on a real local Ray cluster (2 CPUs, no dashboard, shut down after each sweep)."""

import contextlib
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from irl.cli import main
from irl.sweep import parse_seeds, ray_failure
from tests.conftest import CONFIGS, ROOT

SMOKE = str(CONFIGS / "smoke.toml")


def _one_line_error(err):
    lines = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


# Bad input: one line, exit 2, before any Ray task ---------------------------------------------------


@pytest.mark.parametrize(("text", "message"), [("4-2", "names no seed"), ("a-b", "is not a seed or a range")])
def test_a_seed_range_that_parses_to_nothing(tmp_path, capsys, text, message):
    assert main(["sweep", "--config", SMOKE, "--run-dir", str(tmp_path / "s"), "--seeds", text]) == 2
    assert message in _one_line_error(capsys.readouterr().err)
    assert not (tmp_path / "s").exists()


def test_a_seed_that_ray_could_not_finish_reports_its_cause_on_one_line():
    from ray.exceptions import RayTaskError, WorkerCrashedError

    trace = 'Traceback (most recent call last):\n  File "stages.py", line 9, in run\nMemoryError: no room'
    failed = RayTaskError("run_seed_part", trace, MemoryError("no room"), pid=7, ip="192.0.2.2")
    assert str(failed).splitlines()[0].endswith("(pid=7, ip=192.0.2.2)")  # Ray's first line: no cause
    assert ray_failure(failed) == "MemoryError: no room (rerun the same sweep: finished stages are kept)"
    crashed = ray_failure(WorkerCrashedError())
    assert crashed.startswith("The worker died unexpectedly") and "\n" not in crashed


def test_seed_ranges_and_lists():
    assert parse_seeds("0-4") == [0, 1, 2, 3, 4]
    assert parse_seeds("0-2, 5,1") == [0, 1, 2, 5]


def test_an_address_nothing_answers_at(tmp_path, capsys):
    start = time.monotonic()
    args = ["sweep", "--config", SMOKE, "--run-dir", str(tmp_path / "s"), "--seeds", "0"]
    assert main([*args, "--address", "127.0.0.1:9"]) == 2
    assert "no Ray cluster answers at 127.0.0.1:9" in _one_line_error(capsys.readouterr().err)
    assert time.monotonic() - start < 30


def test_a_local_cluster_that_cannot_start(tmp_path, capsys, monkeypatch):
    (tmp_path / "file").write_text("")
    monkeypatch.setenv("RAY_TMPDIR", str(tmp_path / "file" / "ray"))  # Ray cannot make its session folder
    assert main(["sweep", "--config", SMOKE, "--run-dir", str(tmp_path / "s"), "--seeds", "0"]) == 2
    assert "could not start a local Ray cluster" in _one_line_error(capsys.readouterr().err)
    assert not (tmp_path / "s" / "seeds").exists()


def test_a_config_error_is_reported_once_before_any_task(tmp_path, capsys, write_config):
    config = write_config("[expert]\nalgo = 'ppo'\n")
    assert main(["sweep", "--config", str(config), "--run-dir", str(tmp_path / "s"), "--seeds", "0-4"]) == 2
    assert "expert.algo = 'ppo' is invalid" in _one_line_error(capsys.readouterr().err)
    assert not (tmp_path / "s" / "seeds").exists()


# Real sweeps ------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """Seeds 0-2 of the smoke config; seed 2's folder is sabotaged so that its demos cannot be written."""
    run = tmp_path_factory.mktemp("sweep") / "smoke"
    (run / "seeds" / "2" / "demos.npz").mkdir(parents=True)  # a folder where the file must go
    assert main(["sweep", "--config", SMOKE, "--run-dir", str(run), "--seeds", "0-2"]) == 0
    return run


@pytest.mark.slow
def test_a_smoke_sweep_writes_every_seed_and_the_statistics(swept):
    for seed in (0, 1):
        assert (swept / f"seeds/{seed}/report/index.html").is_file()
    summary = json.loads((swept / "sweep/summary.json").read_text())
    assert summary["seeds"] == [0, 1, 2] and summary["finished"] == 2
    success = summary["policies"]["expert"]["success_rate"]
    assert success["n"] == 2 and success["mean"] == 1.0 and success["iqm_ci95"] == [1.0, 1.0]
    mixture = summary["policies"]["projection/mixture"]["normalised_mean_return"]
    lo, hi = mixture["mean_ci95"]
    assert lo <= mixture["mean"] <= hi and len(mixture["values"]) == 2
    assert set(summary["methods"]) == {"max-margin", "projection"}
    html = (swept / "sweep/report/index.html").read_text()
    assert "IQM" in html and "data:image/png;base64," in html


@pytest.mark.slow
def test_a_seed_that_fails_is_in_the_summary_and_the_others_finish(swept):
    summary = json.loads((swept / "sweep/summary.json").read_text())
    assert list(summary["failed"]) == ["2"]
    assert "cannot write" in summary["failed"]["2"] and "\n" not in summary["failed"]["2"]
    assert "seed 2" in (swept / "sweep/report/index.html").read_text()


@pytest.mark.slow
def test_a_sweep_whose_every_seed_fails_still_reports_each_failure(tmp_path):
    run = tmp_path / "smoke"
    (run / "seeds" / "0" / "demos.npz").mkdir(parents=True)  # as above, for the one seed there is
    assert main(["sweep", "--config", SMOKE, "--run-dir", str(run), "--seeds", "0"]) == 0
    summary = json.loads((run / "sweep/summary.json").read_text())
    assert summary["finished"] == 0 and list(summary["failed"]) == ["0"]
    assert "seed 0: " in (run / "sweep/report/index.html").read_text()


@pytest.mark.slow
def test_a_seed_of_a_sweep_equals_a_single_run_with_that_seed(swept, tmp_path):
    alone = tmp_path / "alone"
    assert main(["pipeline", "--config", SMOKE, "--run-dir", str(alone), "--set", "run.seed=1"]) == 0
    in_sweep = json.loads((swept / "seeds/1/evaluation.json").read_text())
    single = json.loads((alone / "evaluation.json").read_text())
    assert in_sweep["policies"].keys() == single["policies"].keys()
    for name, entry in single["policies"].items():
        for key in ("success_rate", "mean_return", "mu"):
            np.testing.assert_allclose(in_sweep["policies"][name][key], entry[key], atol=1e-9, err_msg=name)


# The driver runs the real sweep; seed 1's first task waits, before its pipeline starts, once it has said
# so in a marker file, so the SIGKILL provably lands with seed 0 finished and seed 1 not.
CHILD = """
import sys, time
from pathlib import Path

from irl.sweep import run_seed_part, run_sweep

marker = sys.argv[2]


def seed_1_waits(config_path, run_dir, overrides, stages, share_from, *before, **waited):
    if run_dir.endswith("/1"):
        Path(marker).write_text("seed 1 started")
        while True:
            time.sleep(0.1)
    return run_seed_part(config_path, run_dir, overrides, stages, share_from, *before, **waited)


run_sweep(Path(sys.argv[3]), Path(sys.argv[1]), [0, 1], address=None, overrides=[], log=print,
          task=seed_1_waits, num_cpus=2)
"""


@pytest.mark.slow
def test_a_killed_sweep_reruns_only_the_missing_seeds(tmp_path, capsys):
    run, marker = tmp_path / "smoke", tmp_path / "seed1.marker"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-c", CHILD, str(run), str(marker), SMOKE]
    proc = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.DEVNULL)
    done = run / "seeds/0/sweep_seed.json"
    deadline = time.monotonic() + 300
    while not (done.exists() and marker.exists()) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    try:
        assert done.exists() and marker.exists() and proc.poll() is None, "the sweep never reached its wait"
        proc.send_signal(signal.SIGKILL)
        assert proc.wait(timeout=60) == -signal.SIGKILL
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)  # the Ray processes the killed driver left behind
    assert not (run / "sweep/summary.json").exists()
    finished = {p: p.stat().st_mtime_ns for p in (run / "seeds/0").rglob("*") if p.is_file()}
    capsys.readouterr()
    assert main(["sweep", "--config", SMOKE, "--run-dir", str(run), "--seeds", "0-1"]) == 0
    err = capsys.readouterr().err
    assert "seed 0 is up to date" in err and "1 seed(s) submitted" in err and "seed 1 done" in err
    assert {p: p.stat().st_mtime_ns for p in finished} == finished  # seed 0 was not touched
    assert json.loads((run / "sweep/summary.json").read_text())["finished"] == 2


@pytest.mark.slow
def test_a_sweep_with_transfer_seeds_each_seeds_agents_and_summarises_them(swept, tmp_path, capsys):
    import shutil

    run = tmp_path / "sweep"
    shutil.copytree(swept, run)  # its pipelines are done: the sweep adds the transfer stage alone
    tiny = ["--set", "transfer.timesteps=120", "--set", 'transfer.envs=["PandaReach-v3"]']
    args = ["sweep", "--config", SMOKE, "--run-dir", str(run), "--seeds", "0-1", "--transfer", *tiny]
    learned = {path: path.stat().st_mtime_ns for path in run.glob("seeds/[01]/irl/*/history.json")}
    assert main(args) == 0
    assert {path: path.stat().st_mtime_ns for path in learned} == learned  # no stage before it reran
    seeds = []
    for seed in (0, 1):
        results = json.loads((run / f"seeds/{seed}/transfer/results.json").read_text())
        assert {a["method"] for a in results["agents"]} == {"max-margin", "projection", "true-reward"}
        seeds.append({a["method"]: a["seed"] for a in results["agents"]})
        assert (
            "true reward -> fresh agent (yardstick)" in (run / f"seeds/{seed}/report/report.md").read_text()
        )
    assert seeds[0]["true-reward"] != seeds[1]["true-reward"]  # each seed's agents learn from their own seeds
    summary = json.loads((run / "sweep/summary.json").read_text())
    yardstick = summary["transfer"]["true-reward in PandaReach-v3"]["success_rate"]
    assert yardstick["n"] == 2 and len(yardstick["values"]) == 2
    html = (run / "sweep/report/index.html").read_text()
    assert "Transfer over seeds" in html and "fresh agents in PandaReach-v3: " in html
    capsys.readouterr()
    assert main(args) == 0  # nothing left to do: every seed's transfer is up to date
    err = capsys.readouterr().err
    assert err.count("is up to date") == 2 and "submitted" not in err
    assert main([*args, "--set", "transfer.timesteps=130"]) == 0  # a changed setting reruns what it feeds
    assert "2 seed(s) submitted" in capsys.readouterr().err
    for seed in (0, 1):
        assert json.loads((run / f"seeds/{seed}/transfer/results.json").read_text())["timesteps"] == 130
    assert {path: path.stat().st_mtime_ns for path in learned} == learned
