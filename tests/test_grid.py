"""The grid axis of `irl sweep`: parsing, bad input before any task, nested demonstrations, one expert per
seed across cells, and a real grid on a local Ray cluster."""

import json
import shutil

import numpy as np
import pytest

from common.errors import UserError
from irl.cli import main
from irl.grid import Cell, grid_cells, parse_grid
from tests.conftest import CONFIGS

SMOKE = str(CONFIGS / "smoke.toml")


def _one_line_error(err):
    lines = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_grid_flags_parse_into_the_product_of_their_values():
    grid = parse_grid(["demos.episodes=1,2, 5", "irl.epsilon=0.01,0.02"])
    assert grid == {"demos.episodes": ["1", "2", "5"], "irl.epsilon": ["0.01", "0.02"]}
    cells = grid_cells(grid)
    assert len(cells) == 6 and cells[0].name == "demos.episodes=1,irl.epsilon=0.01"
    assert cells[0].overrides == ["demos.episodes=1", "irl.epsilon=0.01"]
    assert cells[5].value("demos.episodes") == 5 and cells[5].value("irl.epsilon") == 0.02
    assert grid_cells({}) == [Cell(())] and Cell(()).name == ""


@pytest.mark.parametrize(
    ("flag", "message"),
    [
        ("demos.episodes", "must look like section.key=v1,v2"),
        ("episodes=1,2", "must look like section.key=v1,v2"),
        ("demos.episodes=", "lists an empty value"),
        ("demos.episodes=1,,2", "lists an empty value"),
        ("demos.episodes=1,1", "repeats a value"),
        ("demos.episodes=1/2", "may hold only letters"),
        ("run.seed=1,2", "give the seeds with --seeds"),
    ],
)
def test_a_malformed_grid_flag_is_one_line_and_exit_2(tmp_path, capsys, flag, message):
    run = tmp_path / "s"
    assert main(["sweep", "--config", SMOKE, "--run-dir", str(run), "--seeds", "0", "--grid", flag]) == 2
    assert message in _one_line_error(capsys.readouterr().err)
    assert not run.exists()


def test_a_key_given_twice_is_an_error():
    with pytest.raises(UserError, match="given twice"):
        parse_grid(["demos.episodes=1", "demos.episodes=2"])


@pytest.mark.parametrize(
    ("flag", "message"),
    [
        ("demos.episode=1,2", "unknown key demos.episode"),
        ("demos.episodes=5,0", "--grid cell demos.episodes=0"),
        ("irl.methods=mwal,sarsa", "--grid cell irl.methods=mwal"),
    ],
)
def test_a_cell_the_config_rejects_is_reported_before_any_task(tmp_path, capsys, flag, message):
    run = tmp_path / "s"
    assert main(["sweep", "--config", SMOKE, "--run-dir", str(run), "--seeds", "0-1", "--grid", flag]) == 2
    assert message in _one_line_error(capsys.readouterr().err)
    assert not (run / "grid").exists() and not (run / "sweep").exists()


def test_the_demonstrations_of_a_smaller_n_are_the_first_of_a_larger_one(tmp_path):
    """Nested demonstrations: a curve compares the same episodes growing, not different draws."""
    from experts.demos import load_demos

    for n in (3, 8):
        run = tmp_path / str(n)
        assert main(["expert", "--config", SMOKE, "--run-dir", str(run)]) == 0
        assert main(["demos", "--run-dir", str(run), "--episodes", str(n)]) == 0
    small, large = (
        load_demos(tmp_path / f"{n}/demos.npz", env_id="PandaReach-v3", horizon=50) for n in (3, 8)
    )
    for name, array in small.arrays().items():
        np.testing.assert_array_equal(array, getattr(large, name)[:3], err_msg=name)


def test_a_cell_takes_the_expert_of_the_seeds_first_cell_only_where_its_inputs_are_the_same(tmp_path):
    from irl.pipeline.freshness import Log
    from irl.runner import adopt_stage, prepare_run, run_stage

    lines: list[str] = []
    log: Log = lines.append
    first_config, first = prepare_run(tmp_path / "a", CONFIGS / "smoke.toml", ["demos.episodes=4"])
    run_stage("expert", first_config, first, False, log)
    config, paths = prepare_run(tmp_path / "b", CONFIGS / "smoke.toml", ["demos.episodes=2"])
    assert adopt_stage("expert", config, paths, first, log)
    assert (paths.expert_episodes.read_bytes()) == first.expert_episodes.read_bytes()
    lines.clear()
    run_stage("expert", config, paths, False, log)
    assert lines and "up to date" in lines[0]  # nothing trained again
    assert not adopt_stage("expert", config, paths, first, log)  # already up to date: nothing to take
    other_config, other = prepare_run(tmp_path / "c", CONFIGS / "smoke.toml", ["expert.eval_episodes=8"])
    assert not adopt_stage("expert", other_config, other, first, log)  # other inputs: its own expert
    assert not other.expert_metrics.exists()


# A real grid -------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def gridded(tmp_path_factory):
    """Two cells (8 and 16 demonstrations) x seeds 0-1 of the smoke config; seed 1 of the first cell is
    sabotaged after its expert (its demos cannot be written), and the second cell still takes that expert."""
    run = tmp_path_factory.mktemp("grid") / "smoke"
    (run / "grid/demos.episodes=8/seeds/1/demos.npz").mkdir(parents=True)  # a folder where the file must go
    args = ["sweep", "--config", SMOKE, "--run-dir", str(run), "--seeds", "0-1"]
    assert main([*args, "--grid", "demos.episodes=8,16"]) == 0
    return run


@pytest.mark.slow
def test_a_grid_runs_every_cell_and_seed_into_one_summary_and_a_curve(gridded):
    summary = json.loads((gridded / "sweep/summary.json").read_text())
    assert summary["grid"] == {"demos.episodes": ["8", "16"]} and summary["seeds"] == [0, 1]
    assert list(summary["cells"]) == ["demos.episodes=8", "demos.episodes=16"]
    assert list(summary["cells"]["demos.episodes=8"]["failed"]) == ["1"]  # the sabotaged one, alone
    assert "cannot write" in summary["cells"]["demos.episodes=8"]["failed"]["1"]
    for name, n, seeds in (("demos.episodes=8", 8, [0]), ("demos.episodes=16", 16, [0, 1])):
        cell = summary["cells"][name]
        assert cell["values"] == {"demos.episodes": n} and cell["finished"] == len(seeds)
        assert {"expert", "bc", "max-margin/mixture", "max-margin/closest"} <= set(cell["policies"])
        assert cell["noise_floor"]["n"] == len(seeds)
        for seed in seeds:
            bc = json.loads((gridded / f"grid/{name}/seeds/{seed}/bc/metrics.json").read_text())
            assert bc["demo_episodes"] == n
    # One expert per seed: the second cell took the first cell's, even where that cell failed later on.
    for seed in (0, 1):
        log = (gridded / f"grid/demos.episodes=16/seeds/{seed}/pipeline.log").read_text()
        assert "expert: taken from" in log
    html = (gridded / "sweep/report/index.html").read_text()
    assert "In true success (IQM over seeds, 95% bootstrap intervals): max-margin/closest is" in html
    assert "data:image/png;base64," in html and (gridded / "sweep/report/curve.png").is_file()


@pytest.mark.slow
def test_a_grid_cell_whose_seed_lost_its_results_reruns_alone(gridded, tmp_path, capsys):
    run = tmp_path / "smoke"
    shutil.copytree(gridded, run)
    (run / "grid/demos.episodes=8/seeds/1/demos.npz").rmdir()  # the sabotage undone: that seed can finish
    lost = run / "grid/demos.episodes=16/seeds/1"
    (lost / "evaluation.json").unlink()
    kept = {
        p: p.stat().st_mtime_ns for p in (run / "grid/demos.episodes=8/seeds/0").rglob("*") if p.is_file()
    }
    capsys.readouterr()
    args = ["sweep", "--config", SMOKE, "--run-dir", str(run), "--seeds", "0-1"]
    assert main([*args, "--grid", "demos.episodes=8,16"]) == 0
    err = capsys.readouterr().err
    assert "2 seed(s) submitted" in err and "seed 1 of demos.episodes=16 done" in err
    assert "seed 1 of demos.episodes=8 done" in err and "seed 0 of demos.episodes=16 is up to date" in err
    summary = json.loads((run / "sweep/summary.json").read_text())
    assert [cell["finished"] for cell in summary["cells"].values()] == [2, 2]
    assert {p: p.stat().st_mtime_ns for p in kept} == kept
    assert (lost / "evaluation.json").is_file()


def _stats(low, high):
    return {"iqm": (low + high) / 2, "iqm_ci95": [low, high]}


def test_the_curve_sentence_says_where_intervals_part_and_names_no_metric_the_run_lacks():
    from irl.report.sweep_report import curve_finding

    def cell(n, bc, mixture):
        policies = {
            "bc": {"success_rate": _stats(*bc), "violation_rate": None},
            "projection/mixture": {"success_rate": _stats(*mixture), "violation_rate": None},
        }
        return {"values": {"demos.episodes": n}, "policies": policies}

    summary = {
        "grid": {"demos.episodes": ["2", "100"]},
        "cells": {
            "demos.episodes=2": cell(2, (0.0, 0.1), (0.9, 1.0)),
            "demos.episodes=100": cell(100, (0.9, 1.0), (0.95, 1.0)),
        },
    }
    assert curve_finding(summary, "success_rate") == (
        "In true success (IQM over seeds, 95% bootstrap intervals): projection/mixture is above BC at "
        "demos.episodes = 2; not apart from BC at demos.episodes = 100."
    )
    assert curve_finding(summary, "violation_rate") == ""  # no style: no sentence about one
    spans = [((0.3, 0.5), (0.0, 0.1)), ((0.0, 0.1), (0.2, 0.4))]  # (BC, mixture) at N = 2 and 100
    for cell, (bc, mixture) in zip(summary["cells"].values(), spans, strict=True):
        cell["policies"]["bc"]["violation_rate"] = _stats(*bc)
        cell["policies"]["projection/mixture"]["violation_rate"] = _stats(*mixture)
    assert curve_finding(summary, "violation_rate") == (  # more violations is worse: said so, not "above"
        "In style violation (IQM over seeds, 95% bootstrap intervals): projection/mixture is better than BC "
        "(breaks the style less often) at demos.episodes = 2; worse than BC (breaks the style more often) "
        "at demos.episodes = 100."  # the verdicts in the order they first hold along the axis
    )


def test_the_curve_sentences_read_each_adversarial_peer_against_bc_and_each_irl_output():
    from irl.report.sweep_report import curve_finding, peers_finding

    def cell(n, bc, mixture, gail):
        policies = {
            "bc": {"success_rate": _stats(*bc)},
            "max-margin/mixture": {"success_rate": _stats(*mixture)},
            "gail-her": {"success_rate": _stats(*gail)},
        }
        return {"values": {"demos.episodes": n}, "policies": policies}

    summary = {
        "grid": {"demos.episodes": ["2", "100"]},
        "cells": {
            "demos.episodes=2": cell(2, (0.0, 0.1), (0.9, 1.0), (0.2, 0.4)),
            "demos.episodes=100": cell(100, (0.9, 1.0), (0.95, 1.0), (0.9, 1.0)),
        },
    }
    assert curve_finding(summary).endswith(
        "gail-her is above BC at demos.episodes = 2; not apart from BC at demos.episodes = 100."
    )
    assert peers_finding(summary) == (
        "Against the adversarial peers, in true success: max-margin/mixture is above gail-her at "
        "demos.episodes = 2; not apart from gail-her at demos.episodes = 100."
    )
    assert peers_finding(summary, "violation_rate") == ""  # no style
    for c in summary["cells"].values():
        del c["policies"]["gail-her"]
    assert peers_finding(summary) == ""  # a sweep without --peers
