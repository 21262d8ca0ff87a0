"""SB3 off-policy learners with Hindsight Experience Replay: TD3 and DDPG for the expert (true reward)
and apprentices (w.phi); SAC and TQC (sb3-contrib) beside them for the agents a recovered reward trains."""

import json
import sys
import time
import zipfile
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from sb3_contrib import TQC
from stable_baselines3 import DDPG, SAC, TD3, HerReplayBuffer
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv
from stable_baselines3.td3.policies import MultiInputPolicy

from common.errors import NumericalError, UserError, first_line
from common.files import atomic_path
from experts.envs import EnvSettings, make_env
from experts.episodes import Episodes


class _PolicyWarmup:
    """An off-policy algorithm that can act with its own (noisy) policy before ``learning_starts``.

    SB3 uses ``learning_starts`` both to delay updates and to act uniformly at random until then. A
    warm-started learner must still delay updates (its fresh HER buffer needs a finished episode), but
    random actions would throw away what it starts from and fill the early-stop window with noise.
    """

    random_warmup = True

    def _sample_action(self, learning_starts: int, action_noise: Any = None, n_envs: int = 1) -> Any:
        return super()._sample_action(  # type: ignore[misc]
            learning_starts if self.random_warmup else 0, action_noise, n_envs
        )

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "random_warmup"]  # type: ignore[misc]


class _Policy(MultiInputPolicy):
    """TD3's policy without SB3's train/eval switching, which only the flag keeps.

    SB3 switches the mode twice per env step (``predict`` and ``train``), each a walk over every
    submodule; these networks (linear layers and ReLUs, no dropout or batch norm) compute the same in
    both modes.
    """

    def set_training_mode(self, mode: bool) -> None:
        self.training = mode


class _TD3(_PolicyWarmup, TD3):
    pass


class _DDPG(_PolicyWarmup, DDPG):
    pass


class _SAC(_PolicyWarmup, SAC):
    pass


class _TQC(_PolicyWarmup, TQC):
    pass


ALGORITHMS: dict[str, type[OffPolicyAlgorithm]] = {"td3": _TD3, "ddpg": _DDPG, "sac": _SAC, "tqc": _TQC}
#: Learners that explore by their policy's entropy: no action noise is added to them.
ENTROPY_ALGORITHMS = ("sac", "tqc")


@dataclass(frozen=True)
class AgentSettings:
    """What an SB3 learner needs; mirrors the [expert] / [apprentice] config sections."""

    algo: str
    timesteps: int
    learning_rate: float
    batch_size: int
    tau: float
    gamma: float
    net_arch: tuple[int, ...]
    buffer_size: int
    learning_starts: int
    her_strategy: str
    her_k: int
    noise: str
    noise_sigma: float


@dataclass(frozen=True)
class EarlyStop:
    """End training once ``is_good`` accepts the last ``episodes`` finished training episodes.

    ``is_good`` gets their achieved and desired goals, each of shape (episodes, T + 1, 3), states s_0 .. s_T.
    The episodes are the learner's own, exploration noise included, so no extra env step is spent.
    """

    episodes: int
    is_good: Callable[[np.ndarray, np.ndarray], bool]


class _Stopper(BaseCallback):
    """A callback that may end training; ``stopped`` says whether it did."""

    stopped = False


class _EarlyStopCallback(_Stopper):
    def __init__(self, rule: EarlyStop) -> None:
        super().__init__()
        self.rule = rule
        self.recent: deque[tuple[np.ndarray, np.ndarray]] = deque(maxlen=rule.episodes)
        self.current: list[dict[str, np.ndarray]] = []
        self.stopped = False

    def _on_training_start(self) -> None:
        self.current = [_first_env(self.model._last_obs)]  # type: ignore[arg-type]  # the reset state s_0

    def _on_step(self) -> bool:
        done, info = bool(self.locals["dones"][0]), self.locals["infos"][0]
        # On the last step the vec env has already reset: the state reached is kept in the info.
        self.current.append(info["terminal_observation"] if done else _first_env(self.locals["new_obs"]))
        if not done:
            return True
        self.recent.append(
            (
                np.stack([o["achieved_goal"] for o in self.current]),
                np.stack([o["desired_goal"] for o in self.current]),
            )
        )
        self.current = [_first_env(self.locals["new_obs"])]
        if len(self.recent) == self.rule.episodes:
            achieved, desired = (np.stack(parts) for parts in zip(*self.recent, strict=True))
            self.stopped = bool(self.rule.is_good(achieved, desired))
        return not self.stopped


@dataclass(frozen=True)
class PeriodicCheck:
    """Every ``every`` env steps, ``score`` the model (e.g. its deterministic success on a few episodes);
    end training once a score reaches ``target``. The budget stays a cap."""

    every: int
    score: Callable[[BaseAlgorithm], float]
    target: float


class _PeriodicCheckCallback(_Stopper):
    def __init__(self, check: PeriodicCheck) -> None:
        super().__init__()
        self.check = check
        self.scores: list[dict[str, float]] = []
        self.stopped = False
        self._started, self._checking_s = time.perf_counter(), 0.0

    def _on_training_start(self) -> None:
        self._started, self._checking_s = time.perf_counter(), 0.0

    def _on_step(self) -> bool:
        if self.num_timesteps % self.check.every:
            return True
        start = time.perf_counter()
        train_s = start - self._started - self._checking_s  # training so far, the checks left out
        score = float(self.check.score(self.model))
        wall = time.perf_counter() - start
        self._checking_s += wall
        self.scores.append(
            {
                "timesteps": self.num_timesteps,
                "score": score,
                "wall_s": round(wall, 3),
                "train_s": round(train_s, 3),
            }
        )
        self.stopped = score >= self.check.target
        return not self.stopped


def _first_env(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {key: value[0] for key, value in obs.items()}


def _action_noise(settings: AgentSettings, action_space: Any) -> Any:
    action_dim = action_space.shape[0]
    mean, sigma = np.zeros(action_dim), settings.noise_sigma * np.ones(action_dim)
    if settings.noise == "gaussian":
        return NormalActionNoise(mean, sigma)
    if settings.noise == "ornstein-uhlenbeck":
        return OrnsteinUhlenbeckActionNoise(mean, sigma)
    return None


def build_model(settings: AgentSettings, env: Any, seed: int) -> BaseAlgorithm:
    """A fresh TD3, DDPG, SAC or TQC model with a HER replay buffer on ``env`` (a VecEnv).

    SAC and TQC take the same settings but their exploration noise (their entropy explores) and keep
    SB3's own policy class and entropy tuning (``ent_coef = "auto"``).
    """
    if settings.algo not in ALGORITHMS:
        raise UserError(f"unknown algorithm {settings.algo!r}; choose one of {', '.join(ALGORITHMS)}")
    torch.set_num_threads(1)  # one thread is fastest for these small networks, and deterministic
    entropy = settings.algo in ENTROPY_ALGORITHMS
    return ALGORITHMS[settings.algo](
        "MultiInputPolicy" if entropy else _Policy,
        env,
        learning_rate=settings.learning_rate,
        buffer_size=settings.buffer_size,
        learning_starts=settings.learning_starts,
        batch_size=settings.batch_size,
        tau=settings.tau,
        gamma=settings.gamma,
        train_freq=1,
        gradient_steps=1,
        action_noise=None if entropy else _action_noise(settings, env.action_space),
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={
            "n_sampled_goal": settings.her_k,
            "goal_selection_strategy": settings.her_strategy,
        },
        # foreach: Adam's update in a few batched calls instead of one per tensor; the same arithmetic.
        policy_kwargs={"net_arch": list(settings.net_arch), "optimizer_kwargs": {"foreach": True}},
        seed=seed,
        device="cpu",
        verbose=0,
    )


def start_from_policy(model: BaseAlgorithm, path: Path) -> None:
    """Copy the networks (actor, critic and their targets) of the model saved at ``path`` into ``model``.

    Only the weights travel: learning rate, batch size, tau, noise and the rest stay those ``model`` was
    built with, and its optimiser starts fresh. The model acts with its policy from the first step.
    """
    saved = load_model(path)
    try:
        model.policy.load_state_dict(saved.policy.state_dict())
    except RuntimeError as exc:
        raise UserError(
            f"model file {path} has other networks than [apprentice] asks for ({first_line(exc)}); "
            "rerun `irl learn --force`"
        ) from None
    model.random_warmup = False  # type: ignore[attr-defined]


def training_env(settings: EnvSettings) -> DummyVecEnv:
    """One monitored env in a DummyVecEnv: HER calls ``compute_reward`` on env 0 only."""
    return DummyVecEnv([lambda: Monitor(make_env(settings))])


def add_episodes(
    model: OffPolicyAlgorithm, episodes: Episodes, reward_fn: Callable[[np.ndarray, np.ndarray], np.ndarray]
) -> int:
    """Put every transition of ``episodes`` into ``model``'s replay buffer; return how many.

    The stored reward is ``reward_fn`` at the state reached, as for the learner's own steps, and HER
    relabels these episodes through ``compute_reward`` like any other: their true rewards are never read.
    """
    buffer, horizon = model.replay_buffer, episodes.horizon
    assert isinstance(buffer, HerReplayBuffer), "apprentices learn with a HER buffer"
    rewards = reward_fn(episodes.achieved_goal[:, 1:], episodes.desired_goal[:, 1:]).astype(np.float32)
    actions = model.policy.scale_action(episodes.action)
    for e in range(len(episodes)):
        for t in range(horizon):
            last = t == horizon - 1
            buffer.add(
                _state(episodes, e, t),
                _state(episodes, e, t + 1),
                actions[e, t][None],
                rewards[e, t][None],
                np.array([last]),
                [{"TimeLimit.truncated": last}],  # a time limit, not a terminal state: keep bootstrapping
            )
    return len(episodes) * horizon


def _state(episodes: Episodes, episode: int, step: int) -> dict[str, np.ndarray]:
    return {
        key: getattr(episodes, key)[episode, step][None]
        for key in ("observation", "achieved_goal", "desired_goal")
    }


def train(
    settings: AgentSettings,
    env: EnvSettings,
    *,
    progress_bar: bool | None = None,
    init_from: Path | None = None,
    early_stop: EarlyStop | None = None,
    replay: Episodes | None = None,
    check: PeriodicCheck | None = None,
) -> tuple[BaseAlgorithm, dict[str, Any]]:
    """Train a model for ``settings.timesteps`` env steps in the env ``env`` describes (its seed is the
    learner's too); return it with its training metrics.

    With ``env.reward_fn`` the env's reward and ``compute_reward`` are replaced by it (apprentice
    training); without, the learner optimises the true task reward (expert training). With ``init_from`` the
    networks start from that saved model (a warm start): every hyperparameter comes from ``settings``,
    the optimiser and the replay buffer start fresh (so no reward of an earlier w is ever replayed), and
    the learner acts with its own noisy policy from the first step. With ``early_stop``,
    ``settings.timesteps`` is a cap: training ends as soon as the rule accepts the latest episodes, and
    the metrics report the env steps actually taken.
    With ``replay`` (episodes already collected, e.g. the loop's random rollouts) the buffer starts with
    their transitions under ``reward_fn``; they count towards ``learning_starts``.
    With ``check`` (the expert's periodic evaluation), training ends once its score reaches its target;
    the scores are in the metrics.
    """
    vec_env = training_env(env)
    model, reused = _prepared_model(settings, vec_env, env.seed, init_from, replay, env.reward_fn)
    checker = None if check is None else _PeriodicCheckCallback(check)
    stops: list[BaseCallback] = [] if checker is None else [checker]
    if early_stop is not None:
        stops.append(_EarlyStopCallback(early_stop))
    start = time.perf_counter()
    progress_bar = sys.stderr.isatty() if progress_bar is None else progress_bar
    model.learn(total_timesteps=settings.timesteps, progress_bar=progress_bar, callback=CallbackList(stops))
    wall = time.perf_counter() - start
    vec_env.close()
    if not all(torch.isfinite(p).all() for p in model.policy.parameters()):
        raise NumericalError(
            f"{settings.algo.upper()} training diverged (non-finite network weights); lower learning_rate"
        )
    return model, {
        "algo": settings.algo,
        "timesteps": model.num_timesteps,
        "budget_timesteps": settings.timesteps,
        "stopped_early": any(isinstance(stop, _Stopper) and stop.stopped for stop in stops),
        "reused_transitions": reused,
        "train_wall_s": round(wall, 3),
        **({} if checker is None else {"checks": checker.scores}),
    }


def _prepared_model(
    settings: AgentSettings,
    env: DummyVecEnv,
    seed: int,
    init_from: Path | None,
    replay: Episodes | None,
    reward_fn: Callable[[np.ndarray, np.ndarray], np.ndarray] | None,
) -> tuple[OffPolicyAlgorithm, int]:
    """A new model, warm from ``init_from`` if given, its buffer started with ``replay``; with the
    number of transitions replayed."""
    model = build_model(settings, env, seed)
    if init_from is not None:
        start_from_policy(model, init_from)
    assert isinstance(model, OffPolicyAlgorithm)
    reused = 0
    if replay is not None:
        if reward_fn is None:
            raise ValueError("replayed episodes need the learned reward_fn")
        reused = add_episodes(model, replay, reward_fn)
    # Set on every start: a saved model carries the value it was trained with, not this run's.
    model.learning_starts = max(0, settings.learning_starts - reused)
    return model, reused


def load_model(path: Path, like: Any = None) -> BaseAlgorithm:
    """Load a saved model of :data:`ALGORITHMS`; a missing or unreadable file is a :class:`UserError`.

    With ``like`` (an env), the model's observation and action spaces must match that env's.
    """
    model = _load_any(path)
    if like is not None:
        for kind in ("observation_space", "action_space"):
            if getattr(model, kind) != getattr(like, kind):
                expected, found = getattr(like, kind), getattr(model, kind)
                raise UserError(
                    f"model file {path} has {kind} {found}, this run's env has {expected}; "
                    "retrain it with --force"
                )
    return model


def _load_any(path: Path) -> BaseAlgorithm:
    if not path.is_file():
        raise UserError(f"model file {path} does not exist; run the stage that trains it first")
    # Acting needs no replay buffer; HER's would demand an env, so load with a tiny plain one.
    no_buffer = {"replay_buffer_class": DictReplayBuffer, "replay_buffer_kwargs": {}, "buffer_size": 1}
    errors = []
    for cls in _classes_to_try(path):
        try:
            return cls.load(path, device="cpu", custom_objects=no_buffer)
        except Exception as exc:  # noqa: BLE001  (SB3 raises many types for a wrong class or a bad file)
            errors.append(f"{cls.__name__}: {exc}")
    names = ", ".join(cls.__name__.lstrip("_") for cls in ALGORITHMS.values())
    raise UserError(f"model file {path} cannot be loaded as {names} ({errors[0]}); retrain with --force")


def _classes_to_try(path: Path) -> list[type[OffPolicyAlgorithm]]:
    """Every learner class, the one whose policy module the file names first: SB3 would also load a TQC
    file as SAC (same actor), which would then fine-tune the wrong critic."""
    try:
        with zipfile.ZipFile(path) as archive:
            module = str(json.loads(archive.read("data"))["policy_class"]["__module__"])
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        module = ""
    named = [cls for name, cls in ALGORITHMS.items() if f".{name}." in module]
    return named + [cls for cls in ALGORITHMS.values() if cls not in named]


def save_model(model: BaseAlgorithm, path: Path) -> None:
    """Save an SB3 model to ``path`` atomically."""
    with atomic_path(path) as tmp, open(tmp, "wb") as handle:
        model.save(handle)
