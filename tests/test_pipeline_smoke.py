"""The whole pipeline on configs/smoke.toml, once, into a temporary folder."""

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from experts.demos import load_demos
from irl.cli import main
from tests.conftest import ROOT, own_copy

ARTIFACTS = [
    "config.toml",
    "expert/metrics.json",
    "expert/evaluation_episodes.npz",
    "demos.npz",
    "expert_features.json",
    "bc/policy.npz",
    "bc/metrics.json",
    "irl/max-margin/history.json",
    "irl/max-margin/iter_000/mu.json",
    "irl/max-margin/iter_001/apprentice.zip",
    "irl/projection/history.json",
    "irl/projection/iter_001/w.json",
    "irl/summary.json",
    "evaluation.json",
    "evaluation_paths.npz",
    "report/index.html",
    "report/report.md",
    "report/margins.png",
    "report/distance_success.png",
    "report/weights.png",
    "report/mu_components.png",
    "report/shortfall.png",
    "report/paths.png",
    "report/reward_max-margin.png",
    "report/reward_projection.png",
]


def test_every_artifact_exists(smoke_run):
    missing = [a for a in ARTIFACTS if not (smoke_run / a).is_file()]
    assert not missing
    assert not list(smoke_run.rglob("*.tmp")), "no temporary file may be left behind"


def test_artifacts_are_consistent(smoke_run):
    demos = load_demos(smoke_run / "demos.npz", env_id="PandaReach-v3", horizon=50)
    assert len(demos) == 16
    features = json.loads((smoke_run / "expert_features.json").read_text())
    assert features["feature_map"] == "reach_rbf" and features["components"][0] == "success"
    assert all(0 <= m <= 1 for m in features["mu"])
    for method in ("max-margin", "projection"):
        history = json.loads((smoke_run / f"irl/{method}/history.json").read_text())
        assert history["method"] == method
        assert [it["index"] for it in history["iterations"]] == [0, 1, 2]  # smoke: 2 apprentices
        lam = np.array(history["mixture"]["lambda"])
        assert np.all(lam >= 0) and lam.sum() == pytest.approx(1.0)
    evaluation = json.loads((smoke_run / "evaluation.json").read_text())
    policies = evaluation["policies"]
    assert {"expert", "random", "max-margin/mixture", "projection/apprentice_2"} <= set(policies)
    assert policies["expert"]["success_rate"] >= 0.95  # the scripted expert
    # The expert stage scored it on the evaluation seeds; evaluate took those episodes as its row.
    expert = json.loads((smoke_run / "expert/metrics.json").read_text())
    assert (expert["success_rate"], expert["mean_return"]) == (
        policies["expert"]["success_rate"],
        policies["expert"]["mean_return"],
    )
    assert policies["expert"]["normalised_success_rate"] == pytest.approx(1.0)
    assert policies["random"]["normalised_mean_return"] == pytest.approx(0.0)
    for entry in policies.values():
        lo, hi = entry["success_ci95"]
        assert 0 <= lo <= entry["success_rate"] <= hi <= 1


def test_report_table_lists_every_policy(smoke_run):
    evaluation = json.loads((smoke_run / "evaluation.json").read_text())
    markdown = (smoke_run / "report/report.md").read_text()
    html = (smoke_run / "report/index.html").read_text()
    tables = [block.splitlines() for block in markdown.split("\n\n") if block.startswith("| ")]
    rows, baselines = tables[0], tables[1]
    assert rows[0].startswith("| policy | success (95% CI) | return (95% CI) | norm. success")
    rows = rows[:1] + rows[2:]  # without the |---| line
    # Baselines and transfer: expert, BC (its cost in epochs, not env steps) and each mixture.
    assert (
        "## Baselines and transfer" in markdown and "Success in PandaReach-v3: behaviour cloning " in markdown
    )
    assert baselines[0] == "| policy | env | goals | success (95% CI) | training cost |"
    bc_row = next(r for r in baselines if r.startswith("| bc |"))
    assert "| PandaReach-v3 | all |" in bc_row and "epochs" in bc_row and "env steps" not in bc_row
    assert (
        sum(r.startswith("| max-margin/mixture") or r.startswith("| projection/mixture") for r in baselines)
        == 2
    )
    assert [r.split(" | ")[0][2:].removesuffix(" \u2020") for r in rows[1:]] == list(evaluation["policies"])
    expert_row = next(r for r in rows if r.startswith("| expert |"))
    assert re.search(r"\| 1\.000 \(0\.\d{3}-1\.000\) \|", expert_row)
    assert html.count("data:image/png;base64,") == 8 and "<table>" in html  # 6 figures, 2 reward maps
    assert "Reward heat map, max-margin: the recovered reward (mean w)" in html
    assert "data:image/gif" not in html and "Rollout clips" not in html  # [report] videos = 0 there
    assert "stable-baselines3 2.9.2" in markdown and "[irl]" in markdown
    # The learner of every stage that trains, as its stamp names it.
    assert "## Learners" in markdown and "- expert: the scripted controller (no training)" in markdown
    assert "- learn max-margin: sb3 td3 + HER, every step" in markdown
    stamp = json.loads((smoke_run / "stamps/learn-projection.json").read_text())
    assert stamp["learner"] == "sb3 td3 + HER, every step"


def test_rerun_is_a_no_op_and_an_irl_edit_reruns_only_what_follows(smoke_run, tmp_path, capsys):
    smoke_run = own_copy(smoke_run, tmp_path)
    capsys.readouterr()
    assert main(["pipeline", "--run-dir", str(smoke_run)]) == 0
    err = capsys.readouterr().err
    for stage in (
        "expert",
        "demos",
        "features",
        "bc",
        "learn max-margin",
        "learn projection",
        "evaluate",
        "report",
    ):
        assert f"{stage}: up to date" in err
    # With nothing to do, no stage module is imported: the no-op rerun loads neither torch nor a solver.
    probe = (
        f"from irl.cli import main; assert main(['pipeline', '--run-dir', {str(smoke_run)!r}]) == 0\n"
        "import sys; print(sorted({'torch', 'cvxpy', 'pybullet', 'matplotlib'} & set(sys.modules)))"
    )
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True, cwd=ROOT)
    assert done.stdout.strip() == "[]"
    before = {a: (smoke_run / a).stat().st_mtime_ns for a in ARTIFACTS}
    assert main(["pipeline", "--run-dir", str(smoke_run), "--set", "irl.max_iterations=1"]) == 0
    changed = {
        a for a in ARTIFACTS if (smoke_run / a).exists() and (smoke_run / a).stat().st_mtime_ns != before[a]
    }
    assert {"expert/metrics.json", "demos.npz", "expert_features.json"}.isdisjoint(changed)
    assert {"irl/max-margin/history.json", "evaluation.json", "report/index.html"} <= changed


def test_a_report_edit_redraws_from_every_evaluated_path_without_reevaluating(smoke_run, tmp_path, capsys):
    smoke_run = own_copy(smoke_run, tmp_path)
    with np.load(smoke_run / "evaluation_paths.npz") as paths:
        assert paths["expert/achieved_goal"].shape == (16, 51, 3)  # every evaluation episode is kept
    evaluated = (smoke_run / "evaluation.json").stat().st_mtime_ns
    capsys.readouterr()
    assert main(["pipeline", "--run-dir", str(smoke_run), "--set", "report.path_episodes=3"]) == 0
    err = capsys.readouterr().err
    assert "evaluate: up to date" in err and "report: up to date" not in err
    assert (smoke_run / "evaluation.json").stat().st_mtime_ns == evaluated
    markdown = (smoke_run / "report/report.md").read_text()
    assert "path_episodes = 3" in markdown
    assert "random pi^(0) included" in markdown and "apprentices pi^(1..n) only" in markdown


@pytest.mark.slow  # 19 s of filming; tests/test_clips.py films an episode and writes a GIF in the fast suite
def test_videos_film_each_policys_clips_and_0_leaves_them_out(smoke_run, tmp_path):
    smoke_run = own_copy(smoke_run, tmp_path)
    assert main(["report", "--run-dir", str(smoke_run), "--set", "report.videos=1"]) == 0
    html = (smoke_run / "report/index.html").read_text()
    markdown = (smoke_run / "report/report.md").read_text()
    # One clip each of expert, BC and the two mixtures.
    assert html.count("data:image/gif;base64,") == 4 and "<h2>Rollout clips</h2>" in html
    assert "![bc: evaluation episode 1](clip_bc.gif)" in markdown
    assert (smoke_run / "report/clip_max-margin_mixture.gif").is_file()
    assert main(["report", "--run-dir", str(smoke_run), "--set", "report.videos=0"]) == 0
    html = (smoke_run / "report/index.html").read_text()
    assert "data:image/gif" not in html and "Rollout clips" not in html
    assert not list((smoke_run / "report").glob("clip_*")), "an earlier report's clips are removed"
    assert (smoke_run / "report/reward_projection.png").is_file()


def test_a_run_without_a_style_has_no_style_columns_or_task_only_agent(smoke_run):
    evaluation = json.loads((smoke_run / "evaluation.json").read_text())
    assert evaluation["style"] == "none" and "task-only" not in evaluation["policies"]
    assert not any("style" in entry for entry in evaluation["policies"].values())
    assert "violation" not in (smoke_run / "report" / "report.md").read_text()
    assert json.loads((smoke_run / "task_only" / "metrics.json").read_text())["trained"] is False
    assert not (smoke_run / "task_only" / "model.zip").exists()


def test_both_methods_share_the_first_apprentice_and_the_random_policys_mu(smoke_run):
    from experts.policies import behaviour_digest

    first = {
        m: json.loads((smoke_run / f"irl/{m}/history.json").read_text()) for m in ("max-margin", "projection")
    }
    assert first["max-margin"]["iterations"][1]["metrics"]["shared"] is False  # it ran first
    assert first["projection"]["iterations"][1]["metrics"]["shared"] is True
    assert first["projection"]["iterations"][0]["mu"] == first["max-margin"]["iterations"][0]["mu"]
    digests = {m: behaviour_digest(smoke_run / f"irl/{m}/iter_001/apprentice.zip") for m in first}
    assert digests["max-margin"] == digests["projection"] is not None
    evaluation = json.loads((smoke_run / "evaluation.json").read_text())["policies"]
    for key in ("success_rate", "mean_return", "mu"):  # the shared apprentice, played once, scores alike
        assert evaluation["max-margin/apprentice_1"][key] == evaluation["projection/apprentice_1"][key]


def test_a_forced_learn_redoes_the_shared_work_too(smoke_run, tmp_path):
    run = own_copy(smoke_run, tmp_path)

    def shared_files():
        return {
            str(p.relative_to(run)): p.stat().st_mtime_ns for p in (run / "irl" / "shared").rglob("*.json")
        }

    before = shared_files()
    assert len(before) >= 3  # mu of the random policy, the first apprentice and its mu, ...
    assert main(["learn", "--run-dir", str(run), "--method", "max-margin", "--force"]) == 0
    history = json.loads((run / "irl/max-margin/history.json").read_text())
    assert history["iterations"][1]["metrics"]["shared"] is False  # retrained, not taken from shared/
    after = shared_files()
    # Every entry the loop needs is redone, none is kept from before (the rest were the other method's).
    assert len(after) >= 3 and set(after) <= set(before) and all(after[f] > before[f] for f in after)


def test_transfer_trains_fresh_agents_on_each_methods_reward_resumes_and_reaches_the_report(
    smoke_run, tmp_path, capsys
):
    from irl.pipeline.history import load_history, transfer_weights
    from irl.pipeline.rundir import TRUE_REWARD_AGENT

    run = own_copy(smoke_run, tmp_path)
    envs = 'transfer.envs=["PandaReach-v3", "PandaReachJoints-v3"]'
    tiny = ["--set", "transfer.timesteps=120", "--set", envs]
    assert main(["transfer", "--run-dir", str(run), *tiny]) == 0
    results = json.loads((run / "transfer/results.json").read_text())
    agents = {(a["method"], a["env_id"]): a for a in results["agents"]}
    methods = ("max-margin", "projection", TRUE_REWARD_AGENT)
    assert set(agents) == {(m, e) for m in methods for e in results["envs"]}
    for env in results["envs"]:  # the yardstick: the task's sparse reward, success - 1, over the same map
        assert agents[TRUE_REWARD_AGENT, env]["w"] == [1.0, 0.0, 0.0, 0.0]
        assert agents[TRUE_REWARD_AGENT, env]["from_apprentices"] == []
    for (method, _), agent in ((k, a) for k, a in agents.items() if k[0] != TRUE_REWARD_AGENT):
        history = load_history(run / f"irl/{method}/history.json", method)
        indices, w = transfer_weights(history, "mean")
        every_apprentice = [it.index for it in history.apprentices]
        assert agent["from_apprentices"] == indices == every_apprentice and agent["timesteps"] == 120
        assert agent["reused_transitions"] == 0  # from scratch: no buffer, no warm start
        assert agent["w"] == pytest.approx((w / np.linalg.norm(w)).tolist())
    assert len({a["seed"] for a in agents.values()}) == 6  # a seed of its own for each agent
    assert (run / "transfer/max-margin/PandaReachJoints-v3/model.zip").is_file()
    # An interrupted stage keeps its finished agents: without its results file, nothing is retrained.
    (run / "transfer/results.json").unlink()
    capsys.readouterr()
    assert main(["transfer", "--run-dir", str(run)]) == 0
    assert capsys.readouterr().err.count("finished earlier; reused") == 6
    assert main(["report", "--run-dir", str(run)]) == 0
    markdown = (run / "report/report.md").read_text()
    assert "| max-margin reward -> fresh agent | PandaReachJoints-v3 | all |" in markdown
    assert "| bc | PandaReachJoints-v3 | all | cannot act" in markdown
    assert "| true reward -> fresh agent (yardstick) | PandaReachJoints-v3 | all |" in markdown
    assert "the same learner on the true reward: in PandaReach-v3 " in markdown
    assert results["learner"] == "sb3 td3 + HER, every step" in markdown
    # [transfer] envs only choose which agents exist: one env fewer retrains none of the rest.
    capsys.readouterr()
    assert main(["transfer", "--run-dir", str(run), "--set", 'transfer.envs=["PandaReach-v3"]']) == 0
    assert capsys.readouterr().err.count("finished earlier; reused") == 3
    assert [a["env_id"] for a in json.loads((run / "transfer/results.json").read_text())["agents"]] == [
        "PandaReach-v3"
    ] * 3


def test_a_start_box_the_arm_cannot_reach_is_refused_before_any_training(smoke_run, tmp_path, capsys):
    run = own_copy(smoke_run, tmp_path)
    unreachable = "transfer.start_box=[[-0.08, -0.1, 0.12], [0.9, 0.1, 0.28]]"
    capsys.readouterr()
    assert main(["transfer", "--run-dir", str(run), "--set", "transfer.algo=tqc", "--set", unreachable]) == 2
    error = capsys.readouterr().err
    assert "the arm cannot reach [0.9" in error and "shrink the box" in error and "Traceback" not in error
    assert not (run / "transfer").exists()  # refused before any training


@pytest.mark.slow
def test_transfer_with_another_learner_joint_angles_and_drawn_starts(smoke_run, tmp_path, capsys):
    """[transfer] algo, joint control's own learner (joint_algo, joint_net_arch, joint_gradient_steps),
    reward scale, initial entropy coefficient and hold (with its margin), joint_angles and start_box reach
    the agents; the yardstick alone (recovered = false) needs no method's agent, and the same yardstick is
    reused once the methods' agents join."""
    from experts.training import load_model

    run = own_copy(smoke_run, tmp_path)
    box = "transfer.start_box=[[-0.08, -0.1, 0.12], [0.12, 0.1, 0.28]]"
    options = ["transfer.timesteps=120", 'transfer.envs=["PandaReach-v3", "PandaReachJoints-v3"]']
    options += ["transfer.algo=tqc", "transfer.joint_algo=sac", "transfer.joint_net_arch=[24, 8]"]
    options += [
        "transfer.joint_gradient_steps=2",
        "transfer.joint_reward_scale=5",
        "transfer.joint_initial_entropy_coef=0.5",
        "transfer.joint_angles=true",
        "transfer.joint_hold=true",
        "transfer.joint_hold_margin=0.05",
        box,
    ]
    sets = [part for option in options for part in ("--set", option)]
    assert main(["transfer", "--run-dir", str(run), *sets, "--set", "transfer.recovered=false"]) == 0
    results = json.loads((run / "transfer/results.json").read_text())
    assert (results["algo"], results["joint_angles"], len(results["start_box"])) == ("tqc", True, 2)
    assert results["learner"] == (
        "PandaReach-v3: sb3 tqc + HER, every step; "
        "PandaReachJoints-v3: sb3 sac + HER, 2 gradient steps every env step, entropy coefficient from 0.5, "
        "rewards x 5, stays where its critic rates staying as high, less 0.05 of its action's value"
    )
    assert [(a["env_id"], a["algo"]) for a in results["agents"]] == [
        ("PandaReach-v3", "tqc"),
        ("PandaReachJoints-v3", "sac"),
    ]
    plain_w, joints_w = (np.asarray(a["w"]) for a in results["agents"])
    assert np.linalg.norm(plain_w) == pytest.approx(1.0) and joints_w == pytest.approx(5 * plain_w)
    joints = load_model(run / "transfer/true-reward/PandaReachJoints-v3/model.zip")
    plain = load_model(run / "transfer/true-reward/PandaReach-v3/model.zip")
    assert (type(joints).__name__, type(plain).__name__) == ("_SAC", "_TQC")
    assert joints.policy_kwargs["net_arch"] == [24, 8]  # not [apprentice]'s [16]
    assert (joints.ent_coef, plain.ent_coef) == ("auto_0.5", "auto")  # where its coefficient started
    assert plain.policy_kwargs["net_arch"] == [16]  # joint control's layers stay there
    assert joints.observation_space["observation"].shape == (13,)  # 6 of the robot + 7 joint angles
    assert plain.observation_space["observation"].shape == (6,)  # joint angles only in joint control
    capsys.readouterr()
    assert main(["transfer", "--run-dir", str(run), "--set", "transfer.recovered=true"]) == 0  # the rest kept
    assert capsys.readouterr().err.count("finished earlier; reused") == 2  # the yardsticks
    results = json.loads((run / "transfer/results.json").read_text())
    assert len(results["agents"]) == 6
    # The run's own policies, as they are, with the drawn starts (only where they can act: not in joints)
    assert set(results["as_they_are"]) == {"PandaReach-v3"}
    scored = results["as_they_are"]["PandaReach-v3"]
    outputs = {f"{m}/{kind}" for m in ("max-margin", "projection") for kind in ("mixture", "closest")}
    assert {"expert", "random", "bc"} | outputs <= set(scored)
    assert scored["expert"]["success_rate"] >= 0.9  # the scripted expert reaches from any start
    assert main(["report", "--run-dir", str(run)]) == 0
    markdown = (run / "report/report.md").read_text()
    drawn = "PandaReach-v3, starts drawn in [-0.08, -0.1, 0.12]-[0.12, 0.1, 0.28]"
    assert f"| bc (as it is) | {drawn} | all |" in markdown
    assert f"| max-margin/mixture (as it is) | {drawn} | all |" in markdown
    assert f"| true reward -> fresh agent (yardstick) | {drawn} | all |" in markdown
    assert "with starts drawn in the box, in PandaReach-v3, as they are: bc " in markdown


@pytest.mark.slow
def test_fine_tuned_transfer_starts_from_the_envs_task_only_agent(smoke_run, tmp_path, capsys):
    import torch

    from experts.training import load_model

    run = own_copy(smoke_run, tmp_path)
    sets = ["--set", "transfer.timesteps=120", "--set", 'transfer.envs=["PandaReach-v3"]']
    assert main(["transfer", "--run-dir", str(run), *sets, "--set", "transfer.fine_tune=true"]) == 0
    results = json.loads((run / "transfer/results.json").read_text())
    assert results["fine_tune"] is True
    kinds = [(a["method"], a["start"]) for a in results["agents"]]
    rewards = ["max-margin", "projection", "true-reward"]
    assert kinds == [(m, "scratch") for m in rewards] + [("task-only", "scratch")] + [
        (m, "task-only") for m in rewards
    ]
    source = next(a for a in results["agents"] if a["method"] == "task-only")
    assert source.get("w") is None  # the env's own task reward (a Scores row writes no unset part)

    def actor(path):
        return torch.cat([p.flatten() for p in load_model(run / path / "model.zip").actor.parameters()])

    start = actor("transfer/task-only/PandaReach-v3")
    tuned, fresh = (
        actor("transfer/fine-tuned/max-margin/PandaReach-v3"),
        actor("transfer/max-margin/PandaReach-v3"),
    )
    assert (tuned - start).norm() < 0.2 * (fresh - start).norm()  # 20 updates away from where it started
    (run / "transfer/results.json").unlink()
    capsys.readouterr()
    assert main(["transfer", "--run-dir", str(run)]) == 0
    assert capsys.readouterr().err.count("finished earlier; reused") == 7  # the fine-tunes kept too
    assert main(["report", "--run-dir", str(run)]) == 0
    markdown = (run / "report/report.md").read_text()
    assert "| max-margin reward -> task-only agent fine-tuned | PandaReach-v3 | all |" in markdown
    assert "| task reward -> fresh agent (task-only, the fine-tunes' start) | PandaReach-v3 |" in markdown
    assert "fine-tuned on the recovered rewards: max-margin in PandaReach-v3 " in markdown


@pytest.mark.slow
def test_fresh_false_trains_the_fine_tunes_alone(smoke_run, tmp_path, capsys):
    run = own_copy(smoke_run, tmp_path)
    sets = ['transfer.envs=["PandaReach-v3"]', "transfer.timesteps=120", "transfer.fine_tune=true"]
    sets += ["transfer.fresh=false"]
    assert main(["transfer", "--run-dir", str(run), *[a for s in sets for a in ("--set", s)]]) == 0
    results = json.loads((run / "transfer/results.json").read_text())
    kinds = [(a["method"], a["start"]) for a in results["agents"]]
    rewards = ["max-margin", "projection", "true-reward"]
    assert kinds == [("task-only", "scratch")] + [(m, "task-only") for m in rewards]
    assert not (run / "transfer/max-margin").exists()
    assert main(["report", "--run-dir", str(run)]) == 0
    markdown = (run / "report/report.md").read_text()
    assert "fresh agents trained from scratch" not in markdown
    assert "fine-tuned on the recovered rewards: max-margin in PandaReach-v3 " in markdown
    assert "| max-margin reward -> fresh agent |" not in markdown


@pytest.mark.parametrize(
    ("sets", "message"),
    [
        (["transfer.fine_tune_from=nowhere.zip"], "transfer.fine_tune_from = 'nowhere.zip' does not exist"),
        (["transfer.algo=sac"], "is a TD3 agent and transfer.algo = 'sac'; set transfer.algo = 'td3'"),
        (["apprentice.net_arch=[32]"], "has hidden layers [16] and the transfer agents [32]"),
        (["transfer.net_arch=[8, 8]"], "has hidden layers [16] and the transfer agents [8, 8]; set transfer"),
        (['transfer.envs=["PandaReachJoints-v3"]'], "give an agent made for PandaReachJoints-v3"),
        (["transfer.fine_tune=false"], "transfer.fine_tune_from is read only with transfer.fine_tune = true"),
        (['transfer.envs=["PandaReach-v3","PandaReachJoints-v3"]'], "is an agent of one env"),
    ],
)
def test_a_bad_given_fine_tune_source_is_one_line_and_exit_2_before_any_training(
    smoke_run, tmp_path, capsys, sets, message
):
    run = own_copy(smoke_run, tmp_path)
    mine = run / "irl/max-margin/iter_001/apprentice.zip"  # a TD3 agent of PandaReach-v3, layers [16]
    defaults = [
        'transfer.envs=["PandaReach-v3"]',
        "transfer.fine_tune=true",
        f"transfer.fine_tune_from={mine}",
    ]
    args = [a for s in [*defaults, *sets] for a in ("--set", s)]
    assert main(["transfer", "--run-dir", str(run), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1, err
    assert not (run / "transfer").exists()


@pytest.mark.slow
def test_a_given_agent_takes_the_task_only_agents_place_as_the_fine_tunes_start(smoke_run, tmp_path, capsys):
    run = own_copy(smoke_run, tmp_path)
    mine = tmp_path / "mine.zip"
    mine.write_bytes((run / "irl/max-margin/iter_002/apprentice.zip").read_bytes())
    sets = ['transfer.envs=["PandaReach-v3"]', "transfer.timesteps=120", "transfer.fine_tune=true"]
    sets += ["transfer.recovered=false", f"transfer.fine_tune_from={mine}"]
    args = [a for s in sets for a in ("--set", s)]
    assert main(["transfer", "--run-dir", str(run), *args]) == 0
    results = json.loads((run / "transfer/results.json").read_text())
    assert results["fine_tune_from"] == str(mine)
    kinds = [(a["method"], a["start"], a.get("given")) for a in results["agents"]]
    assert kinds == [("true-reward", "scratch", None), ("task-only", "scratch", str(mine))] + [
        ("true-reward", "task-only", None)
    ]
    assert (run / "transfer/task-only/PandaReach-v3/model.zip").read_bytes() == mine.read_bytes()
    (run / "transfer/results.json").unlink()
    capsys.readouterr()
    assert main(["transfer", "--run-dir", str(run)]) == 0
    err = capsys.readouterr().err
    assert "taken earlier; reused" in err and err.count("finished earlier; reused") == 2
    assert main(["report", "--run-dir", str(run)]) == 0
    markdown = (run / "report/report.md").read_text()
    assert f"| your agent {mine} (transfer.fine_tune_from) as it is: the fine-tunes' start |" in markdown
    # Another file at the same path: taken again, and the fine-tune made again from it.
    mine.write_bytes((run / "irl/max-margin/iter_001/apprentice.zip").read_bytes())
    capsys.readouterr()
    assert main(["transfer", "--run-dir", str(run)]) == 0
    err = capsys.readouterr().err
    assert "the agent to fine-tune, scored as it is" in err and "finished earlier; reused" in err
    assert (
        "fine-tuned/true-reward in PandaReach-v3: sb3 td3 + HER, every step, from the task-only agent" in err
    )


def _history(ws, lam):
    """A history.json record with the given apprentices' w's and mixture weights (the rest filler)."""
    from common.records import from_json_data
    from irl.pipeline.schemas import HistoryRecord

    iterations = [
        {"index": i, "w": w, "t": None, "mu": [], "mu_stderr": [], "metrics": {}} for i, w in enumerate(ws)
    ]
    iterations = [{**it, "distance_to_expert": 0.0} for it in iterations]
    mixture = {
        "over": "",
        "indices": list(range(1, len(ws))),
        "lambda": lam,
        "mu": [],
        "distance_to_expert": 0.0,
    }
    filler = dict.fromkeys(("method", "feature_map", "final_t_over", "stop_reason"), "")
    filler |= dict.fromkeys(
        ("gamma", "horizon", "epsilon", "stop_threshold", "noise_floor", "final_t", "apprentice_env_steps"), 0
    )
    filler |= {
        "components": [],
        "mu_expert": [],
        "mu_expert_stderr": [],
        "final_w": [],
        "final_t_below_noise_floor": False,
        "wall_s": 0,
    }
    data = {
        "schema_version": 2,
        **filler,
        "iterations": iterations,
        "mixture": {**mixture, "relative_distance": 0.0},
    }
    return from_json_data(HistoryRecord, data, "test")


def test_transfer_weights_by_each_rule():
    from irl.pipeline.history import transfer_weights

    ws = [None, [3.0, 0.0], [0.0, -1.0], [0.0, 2.0]]
    history = _history(ws, [0.2, 0.5, 0.3])
    assert transfer_weights(history, "largest-lambda")[0] == [2]
    assert transfer_weights(history, "last")[0] == [3]
    indices, w = transfer_weights(history, "mean")  # of the unit w's
    assert indices == [1, 2, 3] and w == pytest.approx([1 / 3, 0.0])
    history = _history(ws, [1 / 3, 1 / 3, 1 / 3])  # MWAL's uniform mixture: the later apprentice
    assert transfer_weights(history, "largest-lambda")[0] == [3]


@pytest.mark.parametrize("name", ["reach.toml", "reach_above.toml", "reach_avoid.toml"])
def test_the_yardstick_agent_learns_the_true_reward_up_to_scale(name):
    from features import LinearReward
    from irl.config import load_config
    from irl.pipeline.wiring import feature_map_of, true_weights

    config = load_config(ROOT / "configs" / name)
    feature_map = feature_map_of(config)
    reward = LinearReward.for_apprentice(feature_map, true_weights(config)[0])
    rng = np.random.default_rng(0)
    desired = rng.uniform([-0.15, -0.15, 0.0], [0.15, 0.15, 0.3], size=(2000, 3))
    achieved = desired + rng.normal(scale=0.08, size=desired.shape)
    style = config.run_style
    if style.active:
        true = style.true_reward(achieved, desired, threshold=0.05)
    else:
        true = -(np.linalg.norm(achieved - desired, axis=-1) >= 0.05).astype(float)  # the env's reward
    scale = np.linalg.norm(true_weights(config)[0])
    assert (true == 0).any() and (true < -1).any() == style.active  # both kinds of state are drawn
    np.testing.assert_allclose(reward(achieved, desired) * scale, true, atol=1e-12)


@pytest.mark.slow  # 23 s of process start-up; the shared first apprentice is checked in the fast suite
def test_methods_side_by_side_give_the_histories_of_a_sequential_run(smoke_run, tmp_path, capsys):
    """[compute] method_processes = 2: the methods learn in two processes after their shared first
    apprentice; every iteration (w, mu, the apprentice's training) and mixture is the sequential one."""
    import shutil

    run = own_copy(smoke_run, tmp_path)
    shutil.rmtree(run / "irl")
    for stamp in (run / "stamps").glob("learn-*.json"):
        stamp.unlink()
    capsys.readouterr()
    assert main(["learn", "--run-dir", str(run), "--set", "compute.method_processes=2"]) == 0
    assert "the first apprentice, shared with the other methods" in capsys.readouterr().err
    for method in ("max-margin", "projection"):
        side = json.loads((run / f"irl/{method}/history.json").read_text())
        alone = json.loads((smoke_run / f"irl/{method}/history.json").read_text())
        assert len(side["iterations"]) == len(alone["iterations"])
        for a, b in zip(side["iterations"], alone["iterations"], strict=True):
            assert a["w"] == pytest.approx(b["w"], abs=1e-9) and a["mu"] == pytest.approx(b["mu"], abs=1e-9)
            assert a["metrics"].get("timesteps") == b["metrics"].get("timesteps")
            assert a["metrics"].get("shared") == b["metrics"].get("shared")
        assert side["mixture"]["lambda"] == pytest.approx(alone["mixture"]["lambda"], abs=1e-6)
        assert side["stop_reason"] == alone["stop_reason"]
        stamp = json.loads((run / f"stamps/learn-{method}.json").read_text())
        assert stamp["cost"]["env_steps"] > 0
    states = dict(line.split(": ", 1) for line in _status(run))
    assert states["learn max-margin"] == states["learn projection"] == "up to date"


def _status(run):
    done = subprocess.run(
        [sys.executable, "-m", "irl.cli", "status", "--run-dir", str(run)],
        capture_output=True, text=True, cwd=ROOT, check=True,
    )  # fmt: skip
    return done.stderr.strip().splitlines()


@pytest.mark.slow  # 18 s: three evaluations and a report of the smoke run
def test_an_apprentice_outside_its_mixture_is_scored_on_its_mu_episodes_unless_all_are_asked(
    smoke_run, tmp_path
):
    from experts.episodes import load_episodes

    run = own_copy(smoke_run, tmp_path)
    before = json.loads((run / "evaluation.json").read_text())["policies"]
    history_file = run / "irl/max-margin/history.json"
    history = json.loads(history_file.read_text())
    closest = min(history["iterations"][1:], key=lambda it: it["distance_to_expert"])["index"]
    other = 3 - closest  # apprentices 1 and 2
    history["mixture"]["lambda"] = [float(i == closest) for i in history["mixture"]["indices"]]
    history_file.write_text(json.dumps(history))  # the other apprentice plays no episode of the mixture
    assert main(["evaluate", "--run-dir", str(run)]) == 0
    policies = json.loads((run / "evaluation.json").read_text())["policies"]
    kept, scored = policies[f"max-margin/apprentice_{closest}"], policies[f"max-margin/apprentice_{other}"]
    assert kept["scored_on"] == "evaluation"
    assert kept["success_rate"] == before[f"max-margin/apprentice_{closest}"]["success_rate"]
    assert policies["max-margin/closest"]["iteration"] == closest
    assert policies["max-margin/closest"]["success_rate"] == kept["success_rate"]
    assert policies["max-margin/mixture"]["success_rate"] == kept["success_rate"]  # lambda puts all on it
    assert scored["scored_on"] == "mu"
    own = load_episodes(run / f"irl/max-margin/iter_{other:03d}/mu_episodes.npz", "")
    assert len(own) == 8 and scored["success_rate"] == float(own.final_success.mean())
    np.testing.assert_allclose(scored["mu"], history["iterations"][other]["mu"], atol=1e-12)  # the loop's own
    assert main(["report", "--run-dir", str(run)]) == 0
    markdown = (run / "report/report.md").read_text()
    assert f"| max-margin/apprentice_{other} \u2020 |" in markdown
    assert f"| max-margin/apprentice_{closest} |" in markdown
    assert "\u2020 An apprentice in no mixture is scored on the episodes" in markdown
    assert main(["evaluate", "--run-dir", str(run), "--set", "evaluate.apprentices=all"]) == 0
    policies = json.loads((run / "evaluation.json").read_text())["policies"]
    assert {entry.get("scored_on") for name, entry in policies.items() if "apprentice_" in name} == {
        "evaluation"
    }
    with np.load(run / "evaluation_paths.npz") as drawn:  # 16 evaluation episodes, not its 8 mu episodes
        assert drawn[f"max-margin/apprentice_{other}/achieved_goal"].shape[0] == 16


@pytest.mark.slow
def test_sbx_apprentices_run_the_loop_and_their_learner_reaches_stamps_metrics_and_report(
    smoke_run, tmp_path
):
    """The same run with sbx TD3 apprentices (batched updates): learn and evaluate rerun, and every place
    that names a learner names this one."""
    run = own_copy(smoke_run, tmp_path)
    learner = ["--set", "apprentice.backend=sbx", "--set", "apprentice.train_freq=4"]
    assert main(["pipeline", "--run-dir", str(run), *learner]) == 0
    name = "sbx td3 + HER, 4 gradient steps every 4 env steps"
    assert json.loads((run / "stamps/learn-max-margin.json").read_text())["learner"] == name
    history = json.loads((run / "irl/max-margin/history.json").read_text())
    assert {it["metrics"]["learner"] for it in history["iterations"][1:]} == {name}
    assert f"- learn projection: {name}" in (run / "report/report.md").read_text()
    evaluation = json.loads((run / "evaluation.json").read_text())
    assert 0.0 <= evaluation["policies"]["max-margin/mixture"]["success_rate"] <= 1.0
