"""A finished run's stamps cover every file a stage wrote: a damaged iteration file makes the learn stage
stale, and `irl learn` redoes the loop from the damaged iteration."""

import json

import pytest

from irl.cli import main
from tests.conftest import own_copy


def _states(capsys, run):
    capsys.readouterr()
    assert main(["status", "--run-dir", str(run)]) == 0
    return dict(line.split(": ", 1) for line in capsys.readouterr().err.strip().splitlines())


def _empty(path):
    path.write_bytes(b"")


def _truncate(path):
    path.write_bytes(path.read_bytes()[:100])


DAMAGE = {"emptied": _empty, "truncated": _truncate, "deleted": lambda path: path.unlink()}


@pytest.mark.parametrize(
    ("name", "how"), [("w.json", "emptied"), ("apprentice.zip", "truncated"), ("mu.json", "deleted")]
)
def test_a_damaged_iteration_file_makes_learn_stale_and_is_redone_from_its_iteration(
    smoke_run, tmp_path, capsys, name, how
):
    run = own_copy(smoke_run, tmp_path)
    assert _states(capsys, run)["learn projection"] == "up to date"
    before = json.loads((run / "irl/projection/history.json").read_text())
    damaged = run / "irl/projection/iter_002" / name
    DAMAGE[how](damaged)
    states = _states(capsys, run)
    assert states["learn projection"].startswith("stale") and states["learn max-margin"] == "up to date"
    assert states["evaluate"].startswith("stale")  # it played that apprentice
    assert main(["learn", "--run-dir", str(run)]) == 0
    err = capsys.readouterr().err
    assert f"{damaged} is missing or not as written; redoing the loop from iteration 2" in err
    assert "learn max-margin: up to date" in err and "resuming after 2 finished iteration(s)" in err
    after = json.loads((run / "irl/projection/history.json").read_text())
    assert [it["index"] for it in after["iterations"]] == [0, 1, 2]
    assert after["iterations"][:2] == before["iterations"][:2]  # kept, not redone
    assert damaged.is_file() and _states(capsys, run)["learn projection"] == "up to date"


def test_a_damaged_manifest_redoes_its_iteration_too(smoke_run, tmp_path, capsys):
    run = own_copy(smoke_run, tmp_path)
    (run / "irl/max-margin/iter_002/files.json").write_text("{", encoding="utf-8")
    assert _states(capsys, run)["learn max-margin"].startswith("stale")
    assert main(["learn", "--run-dir", str(run), "--method", "max-margin"]) == 0
    assert "files.json is missing or not as written" in capsys.readouterr().err
    assert _states(capsys, run)["learn max-margin"] == "up to date"
