"""Policies as batched, deterministic callables: obs dict of (n, dim) arrays -> actions (n, 3)."""

import contextlib
import functools
import hashlib
import random
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch

from common.errors import UserError
from common.files import file_digest
from experts.learners import NETWORKS_DIGEST, critic_values, greedy_actions, is_jax
from features.styles import Style


class Policy(Protocol):
    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray: ...


class ScriptedReacher:
    """Proportional controller toward the goal: the expert that needs no training.

    panda-gym moves the end-effector target by 5 cm per unit action, so ``gain = 1`` asks for the whole
    remaining offset in one step (clipped to the action box).
    """

    def __init__(self, gain: float = 1.0) -> None:
        self.gain = gain

    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        offset = obs["desired_goal"] - obs["achieved_goal"]
        return np.clip(self.gain * offset / 0.05, -1.0, 1.0).astype(np.float32)


class StyledReacher:
    """The scripted reacher that keeps a style, by waypoints (a proportional step toward each). A change
    of what it does bumps its style's version in :mod:`experts.scripted_versions`.

    ``above``: hold a height ``above_margin`` + ``BUFFER`` over the goal until within a third of
    ``above_radius`` of it horizontally, then descend. ``avoid``: while closer than ``ZONE_BUFFER`` to the
    zone (the arm starts 1.1 cm from it), step out sideways at full speed, turned toward the goal as far
    as the step still leaves; then, while the straight segment to the goal passes within ``ZONE_BUFFER``
    of the zone, head for a waypoint outside the zone between the arm's and the goal's bearings
    from its centre.
    """

    BUFFER = 0.03  # above: metres of extra height, as the arm lags its commands by up to a few cm
    DESCENT = 0.4  # the arm overshoots downwards most: descend at 2 cm a step
    NEAR = 1 / 3  # above: descend once this close to the goal horizontally, in units of above_radius
    # avoid (version 3, chosen on the demonstrations of run seeds 0 and 1: notebook, 2026-12-22): the
    # arm rises slowly from its start, so it leaves the zone's band mostly sideways (its outward bearing
    # with the height scaled by LEAVE_RISE) and at the edge of the action box, as the apprentices did.
    ZONE_BUFFER = 0.025
    LEAVE_RISE = 0.3
    LEAVE_OUTWARD = 0.8  # the least outward part of a leaving action (box-scaled, so up to sqrt(3))
    WAYPOINT = 1.3  # the waypoint's distance from the zone's centre, in safe radii

    def __init__(self, style: Style, gain: float = 1.0) -> None:
        self.style, self.gain = style, gain

    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        achieved, goal = obs["achieved_goal"].astype(np.float64), obs["desired_goal"].astype(np.float64)
        target, low, high = {"above": self._above, "avoid": self._avoid}[self.style.name](achieved, goal)
        return np.clip(self.gain * (target - achieved) / 0.05, low, high).astype(np.float32)

    def _above(self, achieved: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        g = self.style.geometry
        far = np.linalg.norm(achieved[:, :2] - goal[:, :2], axis=-1) > g.above_radius * self.NEAR
        hold = np.column_stack([goal[:, :2], goal[:, 2] + g.above_margin + self.BUFFER])
        low = np.array([-1.0, -1.0, -self.DESCENT])
        return np.where(far[:, None], hold, goal), low, np.ones(3)

    def _avoid(self, achieved: np.ndarray, goal: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        g = self.style.geometry
        centre, safe = np.asarray(g.zone_center), g.zone_radius + self.ZONE_BUFFER
        blocked = _segment_distance(centre, achieved, goal) < safe
        n_arm = _unit(achieved - centre)
        n_goal = _unit(goal - centre)
        bisector = n_arm + n_goal
        # Goal straight behind the zone: leave over the top instead of through the middle.
        degenerate = np.linalg.norm(bisector, axis=-1, keepdims=True) < 0.2
        bisector = np.where(degenerate, n_arm + np.array([0.0, 0.0, 1.0]), bisector)
        waypoint = centre + self.WAYPOINT * safe * _unit(bisector)
        # Out of the band first, in one full-speed step: each step in it costs style, and the arm starts
        # 1.1 cm from the zone (notebook, 2026-12-21 evening and 2026-12-22).
        leaving = (self.style.clearance(achieved) < self.ZONE_BUFFER)[:, None]
        target = np.where(leaving, achieved + 0.05 * self._leaving_action(n_arm, goal - achieved), goal)
        return np.where(blocked[:, None] & ~leaving, waypoint, target), -np.ones(3), np.ones(3)

    def _leaving_action(self, n_arm: np.ndarray, to_goal: np.ndarray) -> np.ndarray:
        """A box-scaled action out of the zone's band: the outward bearing (height scaled down, unless the
        arm is nearly straight above or below the centre) turned toward the goal by the largest of a few
        tilts that keeps LEAVE_OUTWARD of it outward."""
        flat = n_arm * np.array([1.0, 1.0, self.LEAVE_RISE])
        out = np.where(np.linalg.norm(n_arm[:, :2], axis=-1, keepdims=True) > 0.2, _unit(flat), n_arm)
        to_goal = _unit(to_goal)
        along = to_goal - (to_goal * out).sum(-1, keepdims=True) * out
        action = _box(out)
        for tilt in (0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0):
            tilted = _box(out + tilt * along)
            action = np.where((tilted * out).sum(-1, keepdims=True) >= self.LEAVE_OUTWARD, tilted, action)
        return action


def _box(v: np.ndarray) -> np.ndarray:
    """``v`` scaled so that its largest component is 1: the edge of the action box, at full speed."""
    return v / np.maximum(np.abs(v).max(-1, keepdims=True), 1e-9)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def _segment_distance(point: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Distance from ``point`` to each segment start -> end, shape (n,)."""
    direction = end - start
    length2 = np.maximum((direction**2).sum(-1), 1e-12)
    s = np.clip(((point - start) * direction).sum(-1) / length2, 0.0, 1.0)
    return np.linalg.norm(start + s[:, None] * direction - point, axis=-1)


class UniformRandom:
    """pi^(0): actions uniform on the action box, from its own generator."""

    def __init__(self, rng: np.random.Generator, action_dim: int = 3) -> None:
        self.rng, self.action_dim = rng, action_dim

    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        n = obs["achieved_goal"].shape[0]
        return self.rng.uniform(-1.0, 1.0, size=(n, self.action_dim)).astype(np.float32)


@contextlib.contextmanager
def _global_random_state_kept() -> Iterator[None]:
    """Leave Python's, numpy's and torch's global generators as they were: SB3's load reseeds them with
    the saved model's seed, and a learner training in this process draws from them (HER's goals, TD3's
    noise). A check's rollouts load the model here with one rollout worker and in the workers with more,
    so without this ``[compute] workers`` would change what the learner learns. A warm start
    (``experts.training.start_from_policy``) loads without it, in the learner's process on any worker
    count: its draws follow the saved model's seed, as every warm-started apprentice's always have."""
    states = random.getstate(), np.random.get_state(), torch.get_rng_state()
    try:
        yield
    finally:
        random.setstate(states[0])
        np.random.set_state(states[1])
        torch.set_rng_state(states[2])


class SB3Policy:
    """A saved SB3 or sbx model acting deterministically: ``model.predict(obs, deterministic=True)``,
    leaner.

    ``predict`` walks every module to set eval mode and copies the observation on each call; in a
    rollout that is a tenth of the time. Eval mode is set once here (the MLPs of TD3 and DDPG have no
    dropout or batch norm, so the mode never changes an action); the arithmetic is predict's own. An sbx
    model's jitted actor reads the flattened numpy observation, as in sbx's ``predict``.

    With ``hold``, a row's action is 0 (panda-gym's "stay": no change of the arm's target) wherever the
    model's own critic rates staying at least as high as its greedy action, less ``hold_margin`` times
    that action's value in size. Where the reward is flat, at the goal, nothing in the actor's loss pins
    its action, and in joint control it wanders through the arm's null space and out (notebook,
    2026-12-22); the critic's own comparison stops it there. The greedy action's value is the one its
    actor was trained to push up, errors included, so a margin asks moving to be clearly better
    (notebook, 2026-12-24).
    """

    def __init__(  # noqa: ANN001  (model: any SB3 or sbx off-policy model)
        self, model, hold: bool = False, hold_margin: float = 0.0
    ) -> None:
        self.model = model
        self.policy = model.policy
        self.policy.set_training_mode(False)
        self.jax = is_jax(model)
        self.hold, self.hold_margin = hold, hold_margin

    @classmethod
    def load(cls, path: Path, like: Any = None) -> "SB3Policy":
        """Load ``path``; with ``like`` (an env) its spaces must match the model's."""
        from experts.training import load_model

        with _global_random_state_kept():
            return cls(load_model(path, like))

    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        if self.jax:
            actions = greedy_actions(self.policy, obs)
        else:
            actions = self._act({key: torch.as_tensor(value) for key, value in obs.items()})
        return self._held(obs, actions) if self.hold else actions

    def _held(self, obs: dict[str, np.ndarray], actions: np.ndarray) -> np.ndarray:
        stay = np.zeros_like(actions)
        moving = critic_values(self.model, obs, actions)
        enough = moving - self.hold_margin * np.abs(moving)
        staying_is_as_good = critic_values(self.model, obs, stay) >= enough
        return np.where(staying_is_as_good[:, None], stay, actions)

    def _act(self, observation: Any) -> np.ndarray:
        with torch.no_grad():
            actions = self.policy._predict(observation, deterministic=True).numpy()
        if self.policy.squash_output:
            actions = self.policy.unscale_action(actions)
        else:
            space = self.policy.action_space
            actions = np.clip(actions, space.low, space.high)
        return np.asarray(actions, dtype=np.float32)


class FlatInputSB3Policy(SB3Policy):
    """A saved SB3 model that reads :func:`experts.bc.policy_inputs` (state, then goal) as one vector:
    GAIL's and AIRL's PPO or SAC generators (:mod:`experts.adversarial`)."""

    @classmethod
    def load(cls, path: Path, like: Any = None) -> "SB3Policy":
        from stable_baselines3 import PPO, SAC

        if not path.is_file():
            raise UserError(f"model file {path} does not exist; run `irl peers` first")
        errors = []
        for algo in (PPO, SAC):
            try:
                with _global_random_state_kept():
                    return cls(algo.load(path, device="cpu"))
            except Exception as exc:  # noqa: BLE001  (SB3 raises many types for a wrong class or a bad file)
                errors.append(exc)
        raise UserError(
            f"model file {path} cannot be loaded as PPO or SAC ({errors[0]}); rerun `irl peers --force`"
        )

    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        from experts.bc import policy_inputs

        return self._act(torch.as_tensor(policy_inputs(obs)))


class NearestDemoReplay:
    """Copies actions without reading the state: at the first step of an episode it picks the
    demonstration whose goal is nearest the episode's, then plays that demonstration's actions step by
    step. Where the demonstrations' motions cover what a goal needs it reaches; where a goal needs
    another motion (a detour on the zone's other side) it shows how copying breaks."""

    def __init__(self, goals: np.ndarray, actions: np.ndarray) -> None:
        self.goals, self.actions = goals, actions  # (m, 3) and (m, T, action_dim)
        self.step, self.picked = 0, np.zeros(0, dtype=np.int64)

    def __call__(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        if self.step % self.actions.shape[1] == 0:  # a new episode: every env of a chunk starts together
            distance = np.linalg.norm(obs["desired_goal"][:, None] - self.goals[None], axis=-1)
            self.picked = np.argmin(distance, axis=1)
        action = self.actions[self.picked, self.step % self.actions.shape[1]]
        self.step += 1
        return action.astype(np.float32)


# Picklable recipes for policies, so worker processes can build their own copy. ``build(chunk)`` is
# called once per chunk of episodes; a random policy draws from a generator seeded by the chunk, so
# results do not depend on how many processes share the work.


@dataclass(frozen=True)
class Scripted:
    """The scripted expert: the plain reacher, or the one that keeps ``style``."""

    gain: float = 1.0
    style: Style = Style("none")

    def build(self, chunk: int, like: Any = None) -> Policy:
        if self.style.active:
            return StyledReacher(self.style, self.gain)
        return ScriptedReacher(self.gain)


@dataclass(frozen=True)
class Random:
    seed: tuple[int, ...]

    def build(self, chunk: int, like: Any = None) -> Policy:
        return UniformRandom(np.random.default_rng([*self.seed, chunk]))


@dataclass(frozen=True)
class Saved:
    """A saved SB3 model, checked against the spaces of ``like`` (an env) when built; with ``hold``, it
    stays where its critic rates staying as high, less ``hold_margin`` (:class:`SB3Policy`)."""

    path: Path
    hold: bool = False
    hold_margin: float = 0.0

    def build(self, chunk: int, like: Any = None) -> Policy:
        # Keyed by content: a model file rewritten within one mtime tick, or copied over with its old
        # mtime, must not be served from the cache.
        return _cached_model(self.path, file_digest(self.path), like, self.hold, self.hold_margin)


@dataclass(frozen=True)
class Cloned:
    """A behaviour-cloned policy's weights file (see :mod:`experts.bc`)."""

    path: Path

    def build(self, chunk: int, like: Any = None) -> Policy:
        return _cached_clone(self.path, file_digest(self.path))


@dataclass(frozen=True)
class Generator:
    """A saved generator (PPO or SAC) of GAIL or AIRL, on flattened inputs."""

    path: Path

    def build(self, chunk: int, like: Any = None) -> Policy:
        return _cached_generator(self.path, file_digest(self.path))


@dataclass(frozen=True)
class NearestDemo:
    """:class:`NearestDemoReplay` of the demonstrations in ``path`` (``demos.npz``)."""

    path: Path
    env_id: str
    horizon: int

    def build(self, chunk: int, like: Any = None) -> Policy:
        from experts.demos import load_demos

        demos = load_demos(self.path, env_id=self.env_id, horizon=self.horizon)
        return NearestDemoReplay(demos.desired_goal[:, 0], demos.action)


PolicySpec = Scripted | Random | Saved | Cloned | Generator | NearestDemo


def behaviour_digest(path: Path) -> str | None:
    """SHA-256 of a saved model's networks, None for a missing or damaged file: of SB3's ``policy.pth``,
    or the digest of its weights an sbx file keeps (:data:`experts.learners.NETWORKS_DIGEST`).

    Two models with equal networks act identically; their files still differ, since SB3 stores save times.
    """
    try:
        with zipfile.ZipFile(path) as archive:
            if "policy.pth" in archive.namelist():
                return hashlib.sha256(archive.read("policy.pth")).hexdigest()
            return archive.read(NETWORKS_DIGEST).decode()
    except (OSError, KeyError, UnicodeDecodeError, zipfile.BadZipFile):
        return None


@functools.lru_cache(maxsize=8)
def _cached_model(path: Path, digest: str | None, like: Any, hold: bool, hold_margin: float) -> SB3Policy:
    policy = SB3Policy.load(path, like)
    policy.hold, policy.hold_margin = hold, hold_margin
    return policy


@functools.lru_cache(maxsize=4)
def _cached_generator(path: Path, digest: str | None) -> SB3Policy:
    return FlatInputSB3Policy.load(path)


@functools.lru_cache(maxsize=4)
def _cached_clone(path: Path, digest: str | None) -> Policy:
    from experts.bc import ClonedPolicy

    return ClonedPolicy.load(path)
