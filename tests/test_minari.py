"""Demonstrations in and out as Minari datasets: the round trip, short episodes and bad datasets."""

import json

import gymnasium as gym
import numpy as np
import pytest

from common.errors import UserError
from experts.envs import make_base_env
from experts.minari_io import dataset_folder, export_episodes, import_episodes
from experts.policies import ScriptedReacher
from experts.rollouts import RolloutRunner
from experts.seeding import Stream, episode_seeds
from features.maps import REACH_THRESHOLD
from irl.cli import main
from tests.conftest import CONFIGS

ENV = "PandaReach-v3"


@pytest.fixture(autouse=True)
def minari_root(tmp_path, monkeypatch):
    """Every test's datasets in a folder of its own."""
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    return tmp_path / "minari"


@pytest.fixture(scope="module")
def scripted():
    from experts.policies import Scripted

    with RolloutRunner(ENV, horizon=50, n_envs=3) as runner:
        return runner.run(Scripted(), episode_seeds(Stream.DEMOS, 0, 6))


def _spaces(
    observation_dim: int = 6, keys: tuple[str, ...] = ("observation", "achieved_goal", "desired_goal")
):
    env = make_base_env(ENV)
    spaces = {k: env.observation_space[k] for k in keys if k != "observation"}
    if "observation" in keys:
        spaces["observation"] = gym.spaces.Box(-10.0, 10.0, (observation_dim,), np.float32)
    action_space = env.action_space
    env.close()
    return gym.spaces.Dict(spaces), action_space


def _write(dataset_id, episodes, *, env_id=ENV, observation_space=None, **columns):
    """A dataset of ``episodes`` (their arrays, with ``columns`` replaced) recorded on ``env_id``."""
    import minari
    from minari.data_collector import EpisodeBuffer

    default_space, action_space = _spaces()
    observation_space = observation_space or default_space
    arrays = {
        "observation": episodes.observation,
        "achieved_goal": episodes.achieved_goal,
        "desired_goal": episodes.desired_goal,
        **columns,
    }
    buffers = [
        EpisodeBuffer(
            id=e,
            observations={k: arrays[k][e] for k in observation_space.spaces},
            actions=columns.get("action", episodes.action)[e],
            rewards=list(episodes.true_reward[e]),
            terminations=[False] * 50,
            truncations=[False] * 49 + [True],
        )
        for e in range(len(episodes))
    ]
    spec = gym.spec(env_id)
    minari.create_dataset_from_buffers(
        dataset_id, buffers, env=spec, observation_space=observation_space, action_space=action_space
    )


def _import(dataset_id, episodes=4, short="refuse"):
    return import_episodes(
        dataset_id, env_id=ENV, horizon=50, episodes=episodes, threshold=REACH_THRESHOLD, short=short
    )


def test_exported_episodes_import_as_the_same_arrays(scripted):
    folder = export_episodes(scripted, "panda/reach-test-v0", ENV, algorithm="scripted", description="test")
    assert folder == dataset_folder("panda/reach-test-v0") and (folder / "data").is_dir()
    back = _import("panda/reach-test-v0", episodes=6)
    for name, array in scripted.arrays().items():
        np.testing.assert_array_equal(getattr(back, name), array, err_msg=name)
    with pytest.raises(UserError, match="already exists"):
        export_episodes(scripted, "panda/reach-test-v0", ENV, algorithm="scripted", description="test")


def _terminated_dataset(dataset_id: str, episodes: int = 3) -> None:
    """Episodes recorded as panda-gym ends them: on success (the scripted reacher needs a few steps)."""
    import minari
    from minari.data_collector import EpisodeBuffer

    env, policy, buffers = gym.make(ENV), ScriptedReacher(), []
    for seed in range(episodes):
        obs, _ = env.reset(seed=seed)
        observations, actions, rewards, terminations, truncations = [obs], [], [], [], []
        while not (terminations and (terminations[-1] or truncations[-1])):
            actions.append(policy({k: v[None] for k, v in obs.items()})[0])
            obs, reward, terminated, truncated, _ = env.step(actions[-1])
            observations.append(obs)
            rewards.append(reward)
            terminations.append(terminated)
            truncations.append(truncated)
        buffers.append(
            EpisodeBuffer(
                id=seed,
                seed=seed,
                observations={k: np.stack([o[k] for o in observations]) for k in obs},
                actions=np.stack(actions),
                rewards=rewards,
                terminations=terminations,
                truncations=truncations,
            )
        )
    minari.create_dataset_from_buffers(dataset_id, buffers, env=gym.spec(ENV))
    env.close()


def test_short_episodes_are_refused_or_held_to_the_horizon():
    _terminated_dataset("panda/reach-short-v0")
    with pytest.raises(UserError, match=r"episode 0 has \d+ steps, the run's horizon is 50; set \[demos\]"):
        _import("panda/reach-short-v0", episodes=3)
    held = _import("panda/reach-short-v0", episodes=3, short="hold")
    assert held.observation.shape == (3, 51, 6) and held.action.shape == (3, 50, 3)
    assert held.success[:, -1].all() and np.all(held.true_reward[:, -1] == 0.0)  # held at the goal
    assert np.all(held.action[:, -1] == 0.0)
    np.testing.assert_array_equal(held.achieved_goal[:, -1], held.achieved_goal[:, -2])
    assert held.seeds.tolist() == [0, 1, 2]  # the reset seeds Minari recorded


@pytest.fixture
def run_config(write_config):
    text = (CONFIGS / "smoke.toml").read_text().replace("[demos]\nepisodes = 16", "[demos]\nepisodes = 4")
    return write_config(text.replace("eval_episodes = 16", "eval_episodes = 4"))


def _expert(run_config, tmp_path, *overrides):
    args = ["expert", "--config", str(run_config), "--run-dir", str(tmp_path / "run")]
    return main(args + [a for o in overrides for a in ("--set", o)])


def test_an_imported_run_has_the_exporting_runs_mu_e_and_no_expert(run_config, tmp_path, capsys):
    original = tmp_path / "run"
    for stage in ("expert", "demos", "features"):
        assert main([stage, "--config", str(run_config), "--run-dir", str(original)]) == 0
    assert main(["demos", "--run-dir", str(original), "--export-minari", "panda/reach-run-v0"]) == 0
    imported = tmp_path / "imported"
    source = 'demos.source="panda/reach-run-v0"'
    for stage in ("expert", "demos", "features"):
        assert main([stage, "--config", str(run_config), "--run-dir", str(imported), "--set", source]) == 0
    from_file = tmp_path / "from_file"  # a .npz of demos.npz's schema is a source too
    for stage in ("expert", "demos", "features"):
        npz = f'demos.source="{original / "demos.npz"}"'
        assert main([stage, "--config", str(run_config), "--run-dir", str(from_file), "--set", npz]) == 0
    mu = {
        r: json.loads((r / "expert_features.json").read_text())["mu"] for r in (original, imported, from_file)
    }
    assert mu[original] == mu[imported] == mu[from_file]
    metrics = json.loads((imported / "expert/metrics.json").read_text())
    assert metrics["algo"] == "imported" and metrics["timesteps"] == 0 and metrics["success_rate"] == 1.0
    assert not (imported / "expert/model.zip").exists()
    capsys.readouterr()
    assert main(["expert", "--run-dir", str(imported)]) == 0  # the dataset's files are its inputs
    assert "expert: up to date" in capsys.readouterr().err


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: "), err
    return err[0]


BAD = {
    "unknown id": ("panda/none-v0", None, "cannot load the local Minari dataset 'panda/none-v0'"),
    "another env": ("panda/dense-v0", dict(env_id="PandaReachDense-v3"), "recorded on PandaReachDense-v3"),
    "a missing key": (
        "panda/nogoal-v0",
        dict(observation_space=_spaces(keys=("observation", "achieved_goal"))[0]),
        "lack the key 'desired_goal'",
    ),
    "a wrong shape": ("panda/wide-v0", "wide", "observation 'observation' has shape (7,)"),
    "NaN values": ("panda/nan-v0", "nan", "NaN or infinite actions"),
    "too few episodes": ("panda/few-v0", "few", "holds 6 episodes, fewer than [demos] episodes = 10"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_dataset_is_refused_with_one_line_and_nothing_written(
    case, scripted, run_config, tmp_path, capsys
):
    dataset_id, how, message = BAD[case]
    extra = []
    if isinstance(how, dict):
        _write(dataset_id, scripted, **how)
    elif how == "wide":
        wide = np.concatenate([scripted.observation, np.zeros((6, 51, 1), np.float32)], axis=2)
        _write(dataset_id, scripted, observation_space=_spaces(observation_dim=7)[0], observation=wide)
    elif how == "nan":
        action = scripted.action.copy()
        action[2, 7, 1] = np.nan
        _write(dataset_id, scripted, action=action)
    elif how == "few":
        _write(dataset_id, scripted)
        extra = ["demos.episodes=10"]
    capsys.readouterr()
    assert _expert(run_config, tmp_path, f'demos.source="{dataset_id}"', *extra) == 2
    assert message in _one_error_line(capsys)
    assert not (tmp_path / "run" / "expert").exists() or not any((tmp_path / "run" / "expert").iterdir())


def test_a_missing_npz_source_and_an_imported_goal_region_are_refused(run_config, tmp_path, capsys):
    assert _expert(run_config, tmp_path, f'demos.source="{tmp_path / "none.npz"}"') == 2
    assert "none.npz does not exist" in _one_error_line(capsys)
    assert _expert(run_config, tmp_path, 'demos.source="panda/x-v0"', 'demos.goal_region="y >= 0"') == 2
    assert "goal_region" in _one_error_line(capsys)


@pytest.mark.slow
def test_an_imported_run_goes_through_the_pipeline_to_the_report(run_config, tmp_path):
    original, imported = tmp_path / "run", tmp_path / "imported"
    for stage in ("expert", "demos"):
        assert main([stage, "--config", str(run_config), "--run-dir", str(original)]) == 0
    assert main(["demos", "--run-dir", str(original), "--export-minari", "panda/reach-run-v0"]) == 0
    source = 'demos.source="panda/reach-run-v0"'
    argv = ["pipeline", "--config", str(run_config), "--run-dir", str(imported), "--set", source]
    assert main([*argv, "--set", "report.videos=1"]) == 0
    evaluation = json.loads((imported / "evaluation.json").read_text())["policies"]
    assert evaluation["expert"]["scored_on"] == "demonstrations" and evaluation["expert"]["mu_distance"] == 0
    html = (imported / "report/index.html").read_text()
    assert "expert (demonstrations)" in html and "there is no expert to play" in html
    assert not (imported / "report/clip_expert.gif").exists() and (imported / "report/clip_bc.gif").exists()
