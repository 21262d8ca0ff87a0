import zipfile

import numpy as np
import pytest

from common.errors import UserError
from experts.demos import ARRAY_FIELDS, load_demos, save_demos
from experts.policies import Scripted
from experts.rollouts import RolloutRunner
from experts.seeding import Stream, episode_seeds


@pytest.fixture(scope="module")
def episodes():
    with RolloutRunner("PandaReach-v3", horizon=50, n_envs=4) as runner:
        return runner.run(Scripted(), episode_seeds(Stream.DEMOS, 0, 4))


@pytest.fixture
def demos_file(tmp_path, episodes):
    path = tmp_path / "demos.npz"
    save_demos(path, episodes, env_id="PandaReach-v3", seed=0)
    return path


def _rewrite(path, **changes):
    with np.load(path) as data:
        contents = {k: data[k] for k in data.files}
    for key, value in changes.items():
        if value is None:
            del contents[key]
        else:
            contents[key] = value
    np.savez(path, **contents)


def test_round_trip(demos_file, episodes):
    loaded = load_demos(demos_file, env_id="PandaReach-v3", horizon=50)
    for name in ARRAY_FIELDS:
        np.testing.assert_array_equal(getattr(loaded, name), getattr(episodes, name))


def _expect(path, message, **kwargs):
    with pytest.raises(UserError) as info:
        load_demos(path, env_id=kwargs.get("env_id", "PandaReach-v3"), horizon=kwargs.get("horizon", 50))
    assert message in str(info.value) and "\n" not in str(info.value)


def test_truncated_file(demos_file):
    data = demos_file.read_bytes()
    demos_file.write_bytes(data[: len(data) // 2])
    _expect(demos_file, "not a readable .npz")


def test_not_an_npz(tmp_path):
    path = tmp_path / "demos.npz"
    path.write_text("hello")
    _expect(path, "not a readable .npz")


def test_missing_file(tmp_path):
    _expect(tmp_path / "demos.npz", "run `irl demos` first")


def test_dropped_key(demos_file):
    _rewrite(demos_file, action=None)
    _expect(demos_file, "lack the key(s) action")


def test_wrong_shape(demos_file, episodes):
    _rewrite(demos_file, achieved_goal=episodes.achieved_goal[:, :-1])
    _expect(demos_file, "achieved_goal has shape (4, 50, 3), expected (4, 51, 3)")


def test_nan(demos_file, episodes):
    bad = episodes.observation.copy()
    bad[1, 3, 0] = np.nan
    _rewrite(demos_file, observation=bad)
    _expect(demos_file, "observation contains NaN")


def test_wrong_dtype(demos_file, episodes):
    _rewrite(demos_file, success=episodes.success.astype(float))
    _expect(demos_file, "success has dtype float64, expected bool")


def test_mismatched_env_horizon_and_version(demos_file):
    _expect(demos_file, "recorded on PandaReach-v3, this run uses PandaPush-v3", env_id="PandaPush-v3")
    _expect(demos_file, "have horizon 50, this run uses 40", horizon=40)
    _rewrite(demos_file, schema_version=np.asarray(99))
    _expect(demos_file, "schema version 99")


def test_empty(demos_file, episodes):
    _rewrite(demos_file, **{name: getattr(episodes, name)[:0] for name in ARRAY_FIELDS})
    _expect(demos_file, "hold no episodes")


def test_pickled_objects_are_refused(demos_file):
    _rewrite(demos_file, action=np.array([object()], dtype=object))
    _expect(demos_file, "not a readable .npz")
    assert zipfile.is_zipfile(demos_file)
