"""Rollout clips: a filmed episode is the evaluated one, and the GIF holds its frames."""

import numpy as np

from experts.envs import EnvSettings, make_env
from experts.filming import Camera, film_episode
from experts.policies import Scripted
from experts.rollouts import RolloutRunner
from experts.seeding import Stream, episode_seeds
from features.styles import Style


def test_a_filmed_episode_is_the_one_a_rollout_on_its_seed_plays():
    style = Style("avoid")
    seed = int(episode_seeds(Stream.EVALUATION, 0, 1)[0])
    with RolloutRunner("PandaReach-v3", 50, n_envs=1, goal_ok=style.goal_ok) as runner:
        played = runner.run(Scripted(style=style), np.array([seed]))
    env = make_env(EnvSettings("PandaReach-v3", 50, Stream.EVALUATION, 0, goal_ok=style.goal_ok))
    camera = Camera(width=64, height=48, every=4, zone=((0.0, 0.0, 0.15), 0.05))
    frames = film_episode(env, Scripted(style=style).build(0), seed, 50, camera)
    assert frames.shape == (1 + 12 + 1, 48, 64, 3) and frames.dtype == np.uint8  # start, every 4th, the last
    assert frames.std() > 0 and not np.array_equal(frames[0], frames[-1])  # the arm moved
    robot = env.unwrapped.robot
    assert np.allclose(robot.get_ee_position(), played.achieved_goal[0, -1], atol=1e-6)
    assert np.allclose(env.unwrapped.task.goal, played.desired_goal[0, -1])
    film_episode(env, Scripted(style=style).build(0), seed, 50, camera)  # the zone is put in the scene once
    assert sum(name == "keep_out_zone" for name in env.unwrapped.sim._bodies_idx) == 1


def test_a_gif_holds_every_episode_and_its_last_frame_held(tmp_path):
    import imageio.v3 as iio

    from irl.report.clips import write_gif

    films = [np.full((3, 8, 10, 3), value, dtype=np.uint8) for value in (0, 120)]
    films[0][1] = 60  # three distinct pictures in the first film, one in the second
    write_gif(films, tmp_path / "clip.gif", every=2)
    frames = iio.imread(tmp_path / "clip.gif", index=None)
    assert frames.shape[1:3] == (8, 10)
    means = [int(round(f.mean())) for f in frames]
    assert means[0] == 0 and 120 in means and means[-1] == 120
    assert not list(tmp_path.glob("*.tmp")), "written atomically"
