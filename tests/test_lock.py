"""One writer per run folder: a second writer exits 2 at once naming the holder and writes nothing; a
holder killed by SIGKILL leaves no stale lock; read-only commands need no lock."""

import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from common.errors import UserError
from common.lock import LOCK_FILE, folder_lock
from tests.conftest import CONFIGS, ROOT

SMOKE = CONFIGS / "smoke.toml"
HOLD = """
import sys, time
from pathlib import Path
from common.lock import folder_lock
with folder_lock(Path(sys.argv[1]), "holder for the test"):
    print("locked", flush=True)
    time.sleep(600)
"""


def _irl(*args: object) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "irl.cli", *map(str, args)]
    return subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=120)


def _start_holder(folder: Path) -> subprocess.Popen:
    """A process that holds the folder's lock, returned once it holds it (it says so)."""
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(folder)], cwd=ROOT, stdout=subprocess.PIPE, text=True
    )
    assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
    return holder


def _snapshot(folder: Path) -> dict[str, tuple[int, str]]:
    return {
        str(p.relative_to(folder)): (p.stat().st_mtime_ns, hashlib.sha256(p.read_bytes()).hexdigest())
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def test_a_second_writer_names_the_holder_exits_2_and_writes_nothing(tmp_path):
    run = tmp_path / "run"
    assert _irl("configure", "--config", SMOKE, "--run-dir", run).returncode == 0
    holder = _start_holder(run)
    try:
        before = _snapshot(run)
        started = time.monotonic()
        done = _irl("pipeline", "--config", SMOKE, "--run-dir", run, "--set", "run.seed=7")
        assert time.monotonic() - started < 5.0
        lines = done.stderr.strip().splitlines()
        assert done.returncode == 2 and len(lines) == 1 and "Traceback" not in done.stderr
        assert f"pid {holder.pid}" in lines[0] and "holder for the test" in lines[0]
        assert _snapshot(run) == before
    finally:
        holder.kill()
        holder.wait()


def test_a_holder_killed_by_sigkill_leaves_no_stale_lock(tmp_path):
    run = tmp_path / "run"
    holder = _start_holder(run)
    os.kill(holder.pid, signal.SIGKILL)
    holder.wait()
    assert (run / LOCK_FILE).is_file()  # the file stays; the OS lock went with its holder
    started = time.monotonic()
    with folder_lock(run, "the next command"):
        assert time.monotonic() - started < 1.0


def test_status_needs_no_lock(tmp_path):
    run = tmp_path / "run"
    assert _irl("configure", "--config", SMOKE, "--run-dir", run).returncode == 0
    holder = _start_holder(run)
    try:
        done = _irl("status", "--run-dir", run)
        assert done.returncode == 0 and "expert: missing" in done.stderr
    finally:
        holder.kill()
        holder.wait()


def test_shared_holders_exclude_an_exclusive_one(tmp_path):
    """The per-method tasks of one sweep seed share the lock; any other writer is kept out."""
    with folder_lock(tmp_path, "method a", shared=True), folder_lock(tmp_path, "method b", shared=True):
        code = "import sys; from pathlib import Path; from common.lock import folder_lock\n"
        code += "with folder_lock(Path(sys.argv[1]), 'intruder'): pass"
        done = subprocess.run(
            [sys.executable, "-c", code, str(tmp_path)], cwd=ROOT, capture_output=True, text=True
        )
        assert done.returncode != 0 and "is in use by pid" in done.stderr


def test_a_lock_in_a_folder_below_a_file_is_a_user_error(tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(UserError, match="is not a directory"), folder_lock(tmp_path / "file" / "run", "x"):
        pass


@pytest.mark.slow
def test_two_pipelines_on_one_folder(tmp_path):
    """The issue's two terminals: the second pipeline exits 2 within 5 s naming the first, the first
    finishes, and every stage is then up to date; the second's config (another seed) is not recorded."""
    run = tmp_path / "run"
    command = [sys.executable, "-m", "irl.cli", "pipeline", "--config", str(SMOKE), "--run-dir", str(run)]
    first = subprocess.Popen(command, cwd=ROOT, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while f'"pid": {first.pid}' not in _lock_text(run):  # the first holds the lock
            assert time.monotonic() < deadline and first.poll() is None
            time.sleep(0.05)
        started = time.monotonic()
        second = _irl("pipeline", "--config", SMOKE, "--run-dir", run, "--set", "run.seed=7")
        assert time.monotonic() - started < 5.0
        assert second.returncode == 2 and f"pid {first.pid}" in second.stderr
        _, err = first.communicate(timeout=600)
        assert first.returncode == 0, err
    finally:
        first.kill()
    assert "seed = 0" in (run / "config.toml").read_text()
    status = _irl("status", "--run-dir", run)
    states = dict(line.split(": ", 1) for line in status.stderr.strip().splitlines())
    assert states.pop("transfer") == states.pop("peers") == "missing"  # not part of the pipeline
    assert len(states) == 9 and set(states.values()) == {"up to date"}


def _lock_text(folder: Path) -> str:
    try:
        return (folder / LOCK_FILE).read_text()
    except FileNotFoundError:
        return ""


@pytest.mark.slow
def test_a_pipeline_killed_by_sigkill_leaves_the_folder_to_the_next_command(tmp_path):
    run = tmp_path / "run"
    command = [sys.executable, "-m", "irl.cli", "pipeline", "--config", str(SMOKE), "--run-dir", str(run)]
    first = subprocess.Popen(command, cwd=ROOT, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while not (run / "expert" / "metrics.json").is_file():  # well inside its work, lock held
        assert time.monotonic() < deadline and first.poll() is None
        time.sleep(0.05)
    first.kill()
    first.wait()
    started = time.monotonic()
    with folder_lock(run, "the next command"):
        assert time.monotonic() - started < 1.0
    done = _irl("pipeline", "--run-dir", run)
    assert done.returncode == 0, done.stderr
