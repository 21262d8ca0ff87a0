"""The stage registry is the one place stages are declared: the pipeline, parameter files, freshness,
status, CLI, sweep and Makefile all agree with it, and the generated files are current."""

import re
import subprocess

import pytest

from irl.cli import COMMANDS, _parser
from irl.generated import generated_files
from irl.runner import prepare_run, stage_status
from irl.stages import BY_NAME, PIPELINE, STAGES, sweep_parts
from tests.conftest import CONFIGS, ROOT

MAKE_COMMANDS = {
    "help",
    "install",
    "install-peers",
    "run",
    "status",
    "sweep",
    "curve",
    "test",
    "test-slow",
    "test-all",
    "test-peers",
    "bench",
    "generated",
    "lint",
}


@pytest.mark.parametrize("path", list(generated_files()), ids=lambda p: str(p.relative_to(ROOT)))
def test_generated_files_are_current(path):
    assert path.read_text(encoding="utf-8") == generated_files()[path], "run `make generated`"


def test_the_makefile_targets_are_the_registrys_stages():
    """Every `## target` line of the Makefile and what it includes is a stage or one of its own commands."""
    text = (ROOT / "Makefile").read_text() + (ROOT / "mk" / "stages.mk").read_text()
    assert "include mk/stages.mk" in (ROOT / "Makefile").read_text()
    targets = set(re.findall(r"^## ([\w-]+)\s*:", text, flags=re.M))
    assert targets - MAKE_COMMANDS == {stage.name for stage in STAGES}


@pytest.mark.parametrize("stage", [s.name for s in STAGES])
def test_each_make_target_runs_its_stage_after_what_it_needs(stage, tmp_path):
    run = tmp_path / "run"
    make = ["make", "-n", "-B", stage, f"RUN={run}", f"CONFIG={CONFIGS / 'smoke.toml'}", "INSTALLED="]
    lines = subprocess.run(make, cwd=ROOT, capture_output=True, text=True, check=True).stdout.splitlines()
    ran = [m.group(1) for line in lines if (m := re.search(r"/irl ([\w-]+) ", line))]
    assert stage in ran
    for earlier in BY_NAME[stage].needs:
        assert earlier in ran and ran.index(earlier) < ran.index(stage)


def test_pipeline_cli_and_sweep_come_from_the_registry(tmp_path):
    subcommands = set(_parser()._subparsers._group_actions[0].choices)  # type: ignore[union-attr]
    assert subcommands == {s.name for s in STAGES} | set(COMMANDS)
    methods = ["max-margin", "projection"]
    first, per_method, last = sweep_parts(methods)
    assert first + ["learn"] + last[1:] == [s.name for s in PIPELINE] and last[0] == "learn"
    assert per_method == [f"learn:{m}" for m in methods]
    assert not any(s.name == "transfer" for s in PIPELINE)


def test_parameter_files_and_status_follow_the_registry(tmp_path):
    config, paths = prepare_run(tmp_path / "run", CONFIGS / "smoke.toml", [])
    assert sorted(p.stem for p in (tmp_path / "run" / "params").iterdir()) == sorted(BY_NAME)
    learn = (tmp_path / "run" / "params" / "learn.toml").read_text()
    assert "[irl]" in learn and "[bc]" not in learn
    expected = [
        f"learn {m}" if s.per_method else s.name
        for s in STAGES
        for m in (config.irl.methods if s.per_method else [None])
    ]
    assert list(stage_status(config, paths)) == expected
