"""The env factory: panda-gym headless, fixed horizon, reseeded every reset, optional learned reward."""

import contextlib
import ctypes
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import panda_gym  # noqa: F401  (registers the Panda envs)

from common.errors import UserError
from experts.seeding import Stream, draw_seeds, stream_rng

_LIBC = ctypes.CDLL(None)


@contextlib.contextmanager
def _quiet_c_output() -> Any:
    """Silence stdout and stderr at the file-descriptor level: pybullet's C code prints on connect."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = {fd: os.dup(fd) for fd in (1, 2)}
    try:
        with open(os.devnull, "w") as devnull:
            for fd in saved:
                os.dup2(devnull.fileno(), fd)
        yield
    finally:
        _LIBC.fflush(None)  # C stdio may still hold what was printed; flush it into /dev/null
        for fd, copy in saved.items():
            os.dup2(copy, fd)
            os.close(copy)


#: info keys where the true task's signal is kept, for evaluation only.
TRUE_REWARD = "true_reward"
TRUE_SUCCESS = "is_success"


_ENV_STEPS = [0]  # env steps taken in this process (and reported back by its rollout workers)


def env_steps() -> int:
    """Env steps taken so far by this process's envs and by the rollout workers it started."""
    return _ENV_STEPS[0]


def count_env_steps(steps: int) -> None:
    """Add env steps taken elsewhere (a rollout worker process) to this process's count."""
    _ENV_STEPS[0] += steps


class FixedHorizon(gym.Wrapper):
    """Runs every episode for exactly ``horizon`` steps: reaching the goal never terminates it.

    panda-gym v3 sets ``terminated`` on success; variable-length episodes would make feature expectations
    measure episode length. The true reward and success stay in ``info`` for evaluation.
    """

    def __init__(self, env: gym.Env, horizon: int) -> None:
        super().__init__(env)
        self.horizon = horizon
        self._steps = 0

    def reset(self, **kwargs: Any) -> tuple[Any, dict]:
        self._steps = 0
        return self.env.reset(**kwargs)

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict]:
        obs, reward, _terminated, _truncated, info = self.env.step(action)
        self._steps += 1
        _ENV_STEPS[0] += 1
        info[TRUE_REWARD] = float(reward)
        info[TRUE_SUCCESS] = bool(info.get("is_success", False))
        return obs, float(reward), False, self._steps >= self.horizon, info


class ReseedEachReset(gym.Wrapper):
    """Owns a generator and passes a fresh seed to every ``reset``.

    panda-gym 3.0.7 reseeds its goal sampler from OS entropy on every unseeded ``reset()``, and SB3's
    vector envs pass a seed only once, so without this only the first episode would be reproducible.
    """

    def __init__(self, env: gym.Env, stream: Stream, seed: int) -> None:
        super().__init__(env)
        self._stream, self._rng = stream, stream_rng(stream, seed)
        self.action_space.seed(seed)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        if seed is None:
            seed = int(draw_seeds(self._stream, self._rng, 1)[0])
        return self.env.reset(seed=seed, options=options)


class LearnedReward(gym.Wrapper):
    """Replaces the task reward by w.phi, in ``step`` and in ``compute_reward`` (HER's relabelling).

    Nothing the learner sees comes from the env's own reward: HER calls ``compute_reward`` on this
    wrapper, which never delegates to the env's.
    """

    def __init__(self, env: gym.Env, reward_fn: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> None:
        super().__init__(env)
        self.reward_fn = reward_fn

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict]:
        obs, _true_reward, terminated, truncated, info = self.env.step(action)
        reward = float(self.reward_fn(obs["achieved_goal"], obs["desired_goal"]))
        return obs, reward, terminated, truncated, info

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return np.asarray(self.reward_fn(achieved_goal, desired_goal), dtype=np.float32)


def make_base_env(env_id: str) -> gym.Env:
    """The raw panda-gym env, headless (DIRECT + Tiny renderer), without gymnasium's wrappers."""
    try:
        spec = gym.spec(env_id)
    except gym.error.Error:
        raise UserError(f"unknown env id {env_id!r}; use PandaReach-v3") from None
    with _quiet_c_output():
        env = gym.make(spec, render_mode="rgb_array", renderer="Tiny", disable_env_checker=True).unwrapped
    if (
        not isinstance(env.observation_space, gym.spaces.Dict)
        or "desired_goal" not in env.observation_space.spaces
    ):
        raise UserError(f"env {env_id!r} is not goal-conditioned; use PandaReach-v3")
    return env


GoalFilter = Callable[[np.ndarray], Any]

#: Draws of a goal before a goal filter is declared impossible to satisfy.
MAX_GOAL_DRAWS = 1000


def restrict_goals(env: gym.Env, goal_ok: GoalFilter) -> None:
    """Make the task resample its goal until ``goal_ok(goal)`` holds.

    The draws come from the task's own generator, which every reset seeds, so a reset seed still
    determines the goal.
    """
    task = env.unwrapped.task  # type: ignore[attr-defined]
    sample = task._sample_goal

    def sample_accepted() -> np.ndarray:
        for _ in range(MAX_GOAL_DRAWS):
            goal = sample()
            if bool(goal_ok(goal)):
                return goal
        raise UserError(f"no goal out of {MAX_GOAL_DRAWS} draws is allowed by the goal filter; relax it")

    task._sample_goal = sample_accepted


#: The end-effector's orientation panda-gym's own controller asks for (pointing down), x, y, z, w.
EE_DOWN = np.array([1.0, 0.0, 0.0, 0.0])
#: Inverse-kinematics passes per placement (pybullet's solver starts from the current pose); and how far
#: from the asked position a placement may end (metres) before the position counts as out of reach.
IK_PASSES, IK_TOLERANCE = 8, 0.005
#: Draws of a start position before a start filter is declared impossible to satisfy.
MAX_START_DRAWS = 1000
#: Mixed into each reset seed for the start's draw, so that it is independent of the goal's.
_START_SALT = 0x5747


@dataclass(frozen=True)
class StartBox:
    """Where the end-effector starts: uniform in the box [low, high] (metres), drawn per reset seed;
    with ``start_ok``, redrawn until it accepts (a style's rule). Picklable for worker processes."""

    low: tuple[float, float, float]
    high: tuple[float, float, float]
    start_ok: GoalFilter | None = None


@dataclass(frozen=True)
class EnvVariant:
    """How an env departs from panda-gym's own: the defaults are panda-gym's."""

    #: append the arm's 7 joint angles to the observation (joint control reads its own joints)
    joint_angles: bool = False
    #: None: panda-gym's one start pose; else a start drawn in this box each episode
    starts: StartBox | None = None


#: panda-gym's env as it is.
PLAIN = EnvVariant()


def place_end_effector(env: gym.Env, position: np.ndarray) -> float:
    """Set the arm's joints (from the neutral pose, fingers closed) so that the end-effector is at
    ``position``, pointing down as panda-gym's controller keeps it; return how far from it it ended."""
    robot = env.unwrapped.robot  # type: ignore[attr-defined]
    robot.set_joint_neutral()
    for _ in range(IK_PASSES):
        angles = robot.inverse_kinematics(link=robot.ee_link, position=position, orientation=EE_DOWN)
        robot.set_joint_angles(np.concatenate([angles[:7], robot.neutral_joint_values[7:]]))
    return float(np.linalg.norm(robot.get_ee_position() - position))


def unreachable_corner(env_id: str, box: StartBox) -> str | None:
    """Why the arm cannot start everywhere in ``box`` (a corner out of reach or under the table), or
    None. Checked before any training."""
    if any(lo > hi for lo, hi in zip(box.low, box.high, strict=True)):
        return f"its low corner {list(box.low)} is not below its high corner {list(box.high)}"
    if box.low[2] < 0:
        return f"it reaches below the table top (z = {box.low[2]:g} < 0)"
    env = make_base_env(env_id)
    try:
        env.reset(seed=0)
        for corner in np.array(np.meshgrid(*zip(box.low, box.high, strict=True))).reshape(3, -1).T:
            error = place_end_effector(env, corner)
            if error > IK_TOLERANCE:
                return f"the arm cannot reach {np.round(corner, 3).tolist()} (it stops {error:.3f} m away)"
    finally:
        env.close()
    return None


class RandomStart(gym.Wrapper):
    """Starts each episode with the end-effector at a point of ``box``, drawn from the reset seed.

    The task's goal is drawn first, as panda-gym does, and left alone; the arm is then placed by its
    joints (no motion, no env step). The reward and success are the env's own.
    """

    def __init__(self, env: gym.Env, box: StartBox) -> None:
        super().__init__(env)
        self.box = box

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        self.env.reset(seed=seed, options=options)
        base = self.env.unwrapped
        entropy = base.np_random.integers(2**31) if seed is None else seed  # type: ignore[attr-defined]
        rng = np.random.default_rng([int(entropy), _START_SALT])
        for _ in range(MAX_START_DRAWS):
            start = rng.uniform(self.box.low, self.box.high)
            if self.box.start_ok is None or bool(self.box.start_ok(start)):
                break
        else:
            raise UserError(f"no start out of {MAX_START_DRAWS} draws is allowed by the style; widen the box")
        place_end_effector(base, start)
        obs = base._get_obs()  # type: ignore[attr-defined]
        task = base.task  # type: ignore[attr-defined]
        return obs, {"is_success": task.is_success(obs["achieved_goal"], task.get_goal())}


class JointAngles(gym.ObservationWrapper):
    """Appends the arm's 7 joint angles (radians) to ``observation``; the goals are untouched, so the
    feature map and HER read what they read without it."""

    ARM_JOINTS = 7

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        spaces = dict(env.observation_space.spaces)  # type: ignore[attr-defined]
        robot = spaces["observation"]
        extra = np.full(self.ARM_JOINTS, np.pi * 2, dtype=robot.dtype)
        spaces["observation"] = gym.spaces.Box(
            np.concatenate([robot.low, -extra]), np.concatenate([robot.high, extra]), dtype=robot.dtype
        )
        self.observation_space = gym.spaces.Dict(spaces)

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        robot = self.env.unwrapped.robot  # type: ignore[attr-defined]
        angles = np.array([robot.get_joint_angle(joint=i) for i in range(self.ARM_JOINTS)])
        own = observation["observation"]
        return {**observation, "observation": np.concatenate([own, angles.astype(own.dtype)])}


#: A learned reward: r(achieved_goal, desired_goal), batched over leading axes.
RewardFn = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class EnvSettings:
    """Everything an env of this project is made from: the panda-gym task, the fixed horizon, the seed
    stream and root its resets draw from, the learned reward that replaces the task's (None: the task's
    own), the goals it may draw (None: all) and how it departs from panda-gym (:class:`EnvVariant`).
    Picklable where its functions are (rollout workers and the sweep's tasks receive it)."""

    env_id: str
    horizon: int
    stream: Stream
    seed: int
    reward_fn: RewardFn | None = None
    goal_ok: GoalFilter | None = None
    variant: EnvVariant = PLAIN


def make_env(settings: EnvSettings) -> gym.Env:
    """A fixed-horizon, reseeding env; with a ``reward_fn`` the learner sees only that reward; with
    ``goal_ok`` only goals it accepts are drawn; the ``variant`` adds joint angles or drawn starts."""
    base = make_base_env(settings.env_id)
    if settings.goal_ok is not None:
        restrict_goals(base, settings.goal_ok)
    env: gym.Env = FixedHorizon(base, settings.horizon)
    if settings.variant.starts is not None:
        env = RandomStart(env, settings.variant.starts)
    if settings.variant.joint_angles:
        env = JointAngles(env)
    env = ReseedEachReset(env, settings.stream, settings.seed)
    if settings.reward_fn is not None:
        env = LearnedReward(env, settings.reward_fn)
    return env


def success_threshold(env: gym.Env) -> float:
    return float(env.unwrapped.task.distance_threshold)  # type: ignore[attr-defined]
