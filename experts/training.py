"""Off-policy learners with Hindsight Experience Replay (:mod:`experts.learners`: SB3's TD3, DDPG, SAC,
TQC, or sbx's JAX ports of them and CrossQ) for the expert (true reward), the apprentices (w.phi) and the
agents a recovered reward trains: training, warm starts, early stops, saving and loading."""

import hashlib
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
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv

from common.errors import NumericalError, UserError
from common.files import atomic_path
from experts.envs import EnvSettings, make_env
from experts.episodes import Episodes
from experts.learners import (
    ENTROPY_ALGORITHMS,
    NETWORKS_DIGEST,
    SB3_CLASSES,
    NetworkMismatch,
    backend_of_file,
    copy_networks,
    is_jax,
    learner_class,
    learner_name,
    network_bytes,
    policy_class,
    policy_kwargs,
    sbx_classes,
    weights_finite,
)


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
    backend: str = "sb3"
    train_freq: int = 1  # env steps between updates, and gradient steps in each (one batched call in sbx)
    gradient_steps: int = -1  # gradient steps in each update instead; -1: train_freq's
    target_entropy_per_dim: float = -1.0  # SAC, TQC, CrossQ: their entropy target over the action size
    initial_entropy_coef: float = -1.0  # SAC, TQC, CrossQ: where their tuned coefficient starts; -1: 1.0

    @property
    def updates(self) -> int:
        """Gradient steps in each update."""
        return self.train_freq if self.gradient_steps == -1 else self.gradient_steps

    @property
    def learner(self) -> str:
        name = learner_name(self.backend, self.algo, self.train_freq, self.updates)
        if self.target_entropy_per_dim != -1.0:
            name += f", entropy target {self.target_entropy_per_dim:g} per action dimension"
        if self.initial_entropy_coef != -1.0:
            name += f", entropy coefficient from {self.initial_entropy_coef:g}"
        return name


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


def build_model(
    settings: AgentSettings, env: Any, seed: int, buffer_class: type[HerReplayBuffer] = HerReplayBuffer
) -> BaseAlgorithm:
    """A fresh learner of ``settings.backend`` and ``settings.algo`` with a HER replay buffer
    (``buffer_class``) on ``env`` (a VecEnv).

    SAC, TQC and CrossQ take the same settings but their exploration noise (their entropy explores) and
    keep their library's own policy class and entropy tuning (``ent_coef = "auto"``).
    """
    cls = learner_class(settings.backend, settings.algo)
    torch.set_num_threads(1)  # one thread is fastest for these small networks, and deterministic
    entropy = settings.algo in ENTROPY_ALGORITHMS
    extra: dict[str, Any] = {} if settings.algo == "crossq" else {"tau": settings.tau}  # no target nets
    if entropy and settings.target_entropy_per_dim != -1.0:  # -1: the library's own, "auto"
        extra["target_entropy"] = settings.target_entropy_per_dim * env.action_space.shape[0]
    if entropy and settings.initial_entropy_coef != -1.0:  # -1: "auto", which starts the coefficient at 1
        extra["ent_coef"] = f"auto_{settings.initial_entropy_coef!r}"
    if settings.backend == "sb3":
        extra["device"] = "cpu"
    return cls(
        policy_class(settings.backend, settings.algo),
        env,
        learning_rate=settings.learning_rate,
        buffer_size=settings.buffer_size,
        learning_starts=settings.learning_starts,
        batch_size=settings.batch_size,
        gamma=settings.gamma,
        train_freq=settings.train_freq,
        gradient_steps=settings.updates,
        action_noise=None if entropy else _action_noise(settings, env.action_space),
        replay_buffer_class=buffer_class,
        replay_buffer_kwargs={
            "n_sampled_goal": settings.her_k,
            "goal_selection_strategy": settings.her_strategy,
        },
        policy_kwargs=policy_kwargs(settings.backend, settings.net_arch),
        seed=seed,
        verbose=0,
        **extra,
    )


def start_from_policy(model: BaseAlgorithm, path: Path) -> None:
    """Copy the networks (actor, critic and their targets) of the model saved at ``path`` into ``model``.

    Only the weights travel: learning rate, batch size, tau, noise and the rest stay those ``model`` was
    built with, and its optimiser starts fresh. The model acts with its policy from the first step.
    """
    try:
        copy_networks(model, load_model(path))
    except NetworkMismatch as exc:
        raise UserError(
            f"model file {path} has {exc} than [apprentice] asks for; rerun `irl learn --force`"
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
    # Within the action space: an imported dataset's actions may lie outside the bounds the env clips to.
    actions = np.clip(model.policy.scale_action(episodes.action), -1.0, 1.0)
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
    if not weights_finite(model):
        raise NumericalError(
            f"{settings.algo.upper()} training diverged (non-finite network weights); lower learning_rate"
        )
    return model, {
        "algo": settings.algo,
        "learner": settings.learner,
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
    """Load a saved model of any learner of :mod:`experts.learners`; a missing or unreadable file is a
    :class:`UserError`.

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
    names = "an SB3 or sbx learner"
    raise UserError(f"model file {path} cannot be loaded as {names} ({errors[0]}); retrain with --force")


def _classes_to_try(path: Path) -> list[type[OffPolicyAlgorithm]]:
    """Every learner class of the backend that wrote the file, the one whose policy module the file names
    first: SB3 would also load a TQC file as SAC (same actor), which would then fine-tune the wrong critic."""
    try:
        with zipfile.ZipFile(path) as archive:
            module = str(json.loads(archive.read("data"))["policy_class"]["__module__"])
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        module = ""
    classes = sbx_classes() if backend_of_file(module) == "sbx" else SB3_CLASSES
    named = [cls for name, cls in classes.items() if f".{name}." in module]
    return named + [cls for cls in classes.values() if cls not in named]


def save_model(model: BaseAlgorithm, path: Path) -> None:
    """Save an SB3 or sbx model to ``path`` atomically (an sbx file also holds its networks' digest)."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as handle:
            model.save(handle)
        if is_jax(model):
            with zipfile.ZipFile(tmp, "a") as archive:
                archive.writestr(NETWORKS_DIGEST, hashlib.sha256(network_bytes(model)).hexdigest())
