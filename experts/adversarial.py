"""GAIL and AIRL from imitation (HumanCompatibleAI/imitation 1.0.1) on the run's demonstrations.

The field's adversarial peers of apprenticeship learning: a discriminator tells the demonstrations'
(state, action) pairs from the generator's, and the generator, an SB3 PPO as in imitation's benchmark,
is trained on the discriminator's reward. AIRL's discriminator is shaped so that its base network is a
reward (Fu, Luo & Levine 2018); GAIL's is not.

imitation is an optional extra (``make install-peers``): its package pins SB3 ~=2.2.1 and gymnasium
~=0.29, so it is installed without its pins, beside ours. Its adversarial trainers take Box observations
only: the generator and the discriminator read :data:`experts.bc.INPUT_KEYS` (the robot's state, then
the goal) as one vector, as behaviour cloning does.
"""

import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from common.errors import UserError
from experts.bc import INPUT_KEYS, policy_inputs
from experts.envs import EnvSettings, GoalFilter, RewardFn, make_env
from experts.episodes import Episodes
from experts.seeding import Stream, derived_seed

INSTALL_HINT = "run `make install-peers` (imitation without its outdated pins; see the README)"


def require_imitation() -> None:
    """A one-line error unless imitation's adversarial trainers import (an optional extra, with its
    tensorboard dependency)."""
    try:
        import imitation.algorithms.adversarial.common  # noqa: F401
    except ImportError as exc:
        raise UserError(
            f"GAIL and AIRL need the optional package imitation ({exc}); {INSTALL_HINT}"
        ) from None


class GoalInputs(gym.ObservationWrapper):
    """The Dict observation as one vector, :func:`experts.bc.policy_inputs`: imitation's adversarial
    trainers reject Dict observations."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        parts = [env.observation_space[key] for key in INPUT_KEYS]  # type: ignore[index]
        self.observation_space = gym.spaces.Box(
            low=np.concatenate([p.low for p in parts]).astype(np.float32),  # type: ignore[attr-defined]
            high=np.concatenate([p.high for p in parts]).astype(np.float32),  # type: ignore[attr-defined]
            dtype=np.float32,
        )

    def observation(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        return policy_inputs(observation)


@dataclass(frozen=True)
class PeerSettings:
    """One adversarial learner: ``method`` ("gail" or "airl"), the env-step ``budgets`` at which its
    generator is kept (increasing; the last is its whole training), the generator's discount and its
    algorithm (``"ppo"`` as in imitation's benchmark, or the off-policy ``"sac"``)."""

    method: str
    budgets: tuple[int, ...]
    gamma: float
    seed: int
    generator: str = "ppo"


#: The generator and discriminator settings of imitation's documented GAIL and AIRL examples (PPO with
#: batch 64, lr 4e-4 / 5e-4, 5 epochs; 8 / 16 discriminator updates a round), with rounds of 4 envs x 512
#: steps (about 41 episodes of 50 steps) so that short budgets still hold several rounds.
N_ENVS = 4
N_STEPS = 512
ROUND_STEPS = N_ENVS * N_STEPS
_PPO: dict[str, dict[str, Any]] = {
    "gail": {"batch_size": 64, "ent_coef": 0.0, "learning_rate": 4e-4, "n_epochs": 5},
    "airl": {
        "batch_size": 64,
        "ent_coef": 0.0,
        "learning_rate": 5e-4,
        "n_epochs": 5,
        "clip_range": 0.1,
        "vf_coef": 0.1,
    },
}
#: The off-policy alternative: SAC with the replay settings of this project's TD3 learners (lr 1e-3, batch
#: 256, tau 0.05, [64, 64]). Its buffer keeps the discriminator's reward of the round it was collected in.
_SAC: dict[str, Any] = {
    "learning_rate": 1e-3,
    "batch_size": 256,
    "tau": 0.05,
    "learning_starts": 1000,
    "buffer_size": 1_000_000,
    "policy_kwargs": {"net_arch": [64, 64]},
}
_DISCRIMINATOR: dict[str, dict[str, Any]] = {
    "gail": {"demo_batch_size": 1024, "n_disc_updates_per_round": 8},
    "airl": {"demo_batch_size": 2048, "n_disc_updates_per_round": 16},
}


def demonstration_trajectories(demos: Episodes) -> list[Any]:
    """The demonstrations as imitation's trajectories of flattened observations (all of one horizon)."""
    from imitation.data.types import Trajectory

    inputs = policy_inputs({key: getattr(demos, key) for key in INPUT_KEYS})  # (E, T + 1, d)
    return [
        Trajectory(obs=inputs[e], acts=demos.action[e].astype(np.float32), infos=None, terminal=True)
        for e in range(len(demos))
    ]


#: Called at each budget with (budget, the generator, the discriminator's reward network or None).
Keep = Callable[[int, Any, Any], None]


def _generator_envs(
    settings: PeerSettings, env_id: str, horizon: int, goal_ok: GoalFilter | None, reward_fn: RewardFn | None
) -> Any:
    """:data:`N_ENVS` flattened envs, each reseeded from its own seed (none of them the evaluation's)."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    def env_maker(index: int) -> Callable[[], gym.Env]:
        seed = derived_seed(settings.seed, f"peers/{settings.method}/env", index)
        env = EnvSettings(env_id, horizon, Stream.PEERS_TRAIN, seed, reward_fn=reward_fn, goal_ok=goal_ok)
        return lambda: GoalInputs(make_env(env))

    return DummyVecEnv([env_maker(i) for i in range(N_ENVS)])


def _generator(settings: PeerSettings, venv: Any, ppo: dict[str, Any]) -> Any:
    import torch
    from stable_baselines3 import PPO, SAC

    torch.set_num_threads(1)  # as every learner here: one thread is fastest for these small networks
    torch.manual_seed(settings.seed)
    common: dict[str, Any] = {"gamma": settings.gamma, "seed": settings.seed, "verbose": 0}
    if settings.generator == "sac":
        return SAC("MlpPolicy", venv, **common, **_SAC)
    return PPO("MlpPolicy", venv, n_steps=N_STEPS, **common, **ppo)


def _rounds_to_budgets(
    settings: PeerSettings, train_round: Callable[[], None], keep: Callable[[int], None]
) -> list[dict[str, Any]]:
    """Rounds of :data:`ROUND_STEPS` env steps; each budget is kept after the last round that fits in it
    (so its env steps are at most the budget), with the env steps and seconds taken so far."""
    records, steps, start = [], 0, time.perf_counter()
    for budget in settings.budgets:
        while steps + ROUND_STEPS <= budget:
            train_round()
            steps += ROUND_STEPS
        keep(budget)
        records.append(
            {"budget": budget, "env_steps": steps, "wall_s": round(time.perf_counter() - start, 3)}
        )
    return records


def train_peer(
    settings: PeerSettings,
    demos: Episodes,
    env_id: str,
    horizon: int,
    keep: Keep,
    goal_ok: GoalFilter | None = None,
) -> list[dict[str, Any]]:
    """Train GAIL or AIRL on ``demos``; at each budget call ``keep`` and record its env steps and seconds.
    A round is :data:`ROUND_STEPS` generator steps, then the discriminator's updates."""
    require_imitation()
    from imitation.algorithms.adversarial.airl import AIRL
    from imitation.algorithms.adversarial.gail import GAIL
    from imitation.rewards.reward_nets import BasicRewardNet, BasicShapedRewardNet
    from imitation.util import logger as imitation_logger
    from imitation.util import networks
    from imitation.util.networks import RunningNorm

    method = settings.method
    if method not in _DISCRIMINATOR:
        raise UserError(f"unknown adversarial method {method!r}; use one of {', '.join(_DISCRIMINATOR)}")
    venv = _generator_envs(settings, env_id, horizon, goal_ok, None)
    try:
        generator = _generator(settings, venv, _PPO[method])
        net_class = BasicRewardNet if method == "gail" else BasicShapedRewardNet
        reward_net = net_class(venv.observation_space, venv.action_space, normalize_input_layer=RunningNorm)
        disc = dict(_DISCRIMINATOR[method])
        disc["demo_batch_size"] = min(disc["demo_batch_size"], len(demos) * demos.horizon)
        trainer_class = GAIL if method == "gail" else AIRL
        with tempfile.TemporaryDirectory(prefix="irl-peers-") as scratch:
            trainer = trainer_class(
                demonstrations=demonstration_trajectories(demos),
                venv=venv,
                gen_algo=generator,
                reward_net=reward_net,
                gen_train_timesteps=ROUND_STEPS,
                gen_replay_buffer_capacity=ROUND_STEPS,
                log_dir=scratch,
                custom_logger=imitation_logger.configure(Path(scratch), format_strs=[]),
                **disc,
            )

            def train_round() -> None:  # AdversarialTrainer.train's round, without its progress bar
                trainer.train_gen(ROUND_STEPS)
                for _ in range(trainer.n_disc_updates_per_round):
                    with networks.training(trainer.reward_train):
                        trainer.train_disc()

            return _rounds_to_budgets(
                settings, train_round, lambda budget: keep(budget, generator, reward_net)
            )
    finally:
        venv.close()


def train_yardstick(
    settings: PeerSettings,
    reward_fn: RewardFn,
    env_id: str,
    horizon: int,
    keep: Keep,
    goal_ok: GoalFilter | None = None,
) -> list[dict[str, Any]]:
    """GAIL's generator, the same learner on the same inputs and budgets, trained on ``reward_fn`` (the
    true reward) instead of a discriminator's: where it fails too, the learner or its budget is the
    limit, not the adversarial reward. Needs only SB3."""
    venv = _generator_envs(settings, env_id, horizon, goal_ok, reward_fn)
    try:
        generator = _generator(settings, venv, _PPO["gail"])

        def train_round() -> None:
            generator.learn(ROUND_STEPS, reset_num_timesteps=False)

        return _rounds_to_budgets(settings, train_round, lambda budget: keep(budget, generator, None))
    finally:
        venv.close()
