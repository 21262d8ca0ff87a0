"""GAIL and AIRL rewards on the apprentices' own learner: off-policy, over phi, relabelled by HER.

imitation's GAIL and AIRL (:mod:`experts.adversarial`) train a PPO generator on flat observations, which
cannot relabel goals, so a table of them against the IRL rows compares learners as much as rewards.
These train the [apprentice] learner (TD3 + HER unless the config says otherwise) on a discriminator's
reward instead, through the same ``compute_reward`` that HER relabels every learned reward with here
(goal-conditioned GAIL, Ding et al. 2019; off-policy adversarial imitation, Kostrikov et al. 2019):

- The discriminator reads what the IRL reward reads, phi(achieved goal, desired goal) of the states:
  HER passes nothing else to ``compute_reward``, and equal inputs make the comparison one of reward
  recovery, not of representation. Its networks and input normalisation are imitation's
  (``BasicRewardNet``, ``BasicShapedRewardNet``, ``RunningNorm``), trained with their binary
  cross-entropy, the demonstrations labelled 1.
- GAIL: the learner's reward is the discriminator's logit f(phi(s')), as imitation's GAIL rewards its
  generator. AIRL: the logit is g(phi(s')) + gamma h(phi(s')) - h(phi(s)) (state-only) and the learner's
  reward is g(phi(s')), the reward AIRL recovers; the shaping needs phi(s), which HER does not pass, and
  leaves the optimal policy unchanged (Ng, Harada & Russell 1999). AIRL's log pi(a|s) term is left out of
  the logit: the TD3 learner's policy is deterministic.
- The reward changes each round, so the buffer computes the reward of every transition it samples, its
  own goal or a relabelled one, when it samples it (:class:`SampledRewards`): nothing stale is replayed.
- Rounds: ``round_steps`` learner env steps, then ``disc_updates`` discriminator steps, each on a batch
  of demonstration transitions against one of the learner's stored ones (its whole buffer, as DAC).
"""

import dataclasses
import pickle
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from common.errors import NumericalError, UserError, first_line
from experts.adversarial import require_imitation
from experts.envs import EnvSettings
from experts.episodes import Episodes
from experts.learners import weights_finite
from experts.training import AgentSettings, build_model, training_env
from features import FeatureMap

#: The same-learner methods; each names its discriminator's shape.
SAME_LEARNER_METHODS = ("gail-her", "airl-her")
DISC_LEARNING_RATE = 1e-3  # Adam, imitation's default for its discriminators


class SampledRewards(HerReplayBuffer):
    """HER's buffer with the reward of every sampled transition, relabelled or not, computed when it is
    sampled, by the env's ``compute_reward`` from the goals stored with it (SB3 replays the reward
    stored at insertion for the transitions it does not relabel)."""

    def _get_real_samples(self, batch_indices: np.ndarray, env_indices: np.ndarray, env: Any = None) -> Any:
        data = super()._get_real_samples(batch_indices, env_indices, env)
        assert self.env is not None, "the buffer computes rewards through its env"
        rewards = self.env.env_method(
            "compute_reward",
            self.next_observations["achieved_goal"][batch_indices, env_indices],
            self.observations["desired_goal"][batch_indices, env_indices],
            [{} for _ in batch_indices],
            indices=[0],  # as HER's relabelling: every env of the vector env carries the same reward
        )[0]
        return data._replace(rewards=self.to_torch(np.asarray(rewards, np.float32).reshape(-1, 1)))


def transition_features(
    feature_map: FeatureMap, achieved_goal: np.ndarray, desired_goal: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """phi(s) and phi(s') of every transition of episodes of goals (E, T + 1, 3): two (E * T, k) arrays."""
    phi = feature_map(achieved_goal, desired_goal).astype(np.float32)
    return phi[:, :-1].reshape(-1, feature_map.dim), phi[:, 1:].reshape(-1, feature_map.dim)


class Discriminator:
    """Tells the demonstrations' transitions (label 1) from the learner's, over phi; its reward for the
    learner is :meth:`reward` (see the module's docstring for GAIL's and AIRL's)."""

    def __init__(self, method: str, feature_map: FeatureMap, gamma: float, seed: int) -> None:
        require_imitation()
        import torch
        from imitation.rewards.reward_nets import BasicRewardNet, BasicShapedRewardNet
        from imitation.util.networks import RunningNorm

        if method not in SAME_LEARNER_METHODS:
            raise ValueError(f"unknown same-learner method {method!r}")
        torch.manual_seed(seed)
        self.feature_map = feature_map
        features = gym.spaces.Box(0.0, 1.0, (feature_map.dim,), np.float32)
        no_action = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)  # read by neither network
        inputs: dict[str, Any] = {
            "use_state": False,
            "use_action": False,
            "use_next_state": True,
            "normalize_input_layer": RunningNorm,
        }
        self.net: Any
        self.reward_net: Any  # what the learner is paid: the whole logit's net, or AIRL's g
        if method == "gail-her":
            self.net = self.reward_net = BasicRewardNet(features, no_action, **inputs)
        else:
            self.net = BasicShapedRewardNet(features, no_action, discount_factor=gamma, **inputs)
            self.reward_net = self.net.base
        self.net.eval()  # RunningNorm's statistics move only during updates
        self.optimiser = torch.optim.Adam(self.net.parameters(), lr=DISC_LEARNING_RATE)

    def _logits(self, phi: np.ndarray, phi_next: np.ndarray) -> Any:
        import torch

        state, next_state = torch.as_tensor(phi), torch.as_tensor(phi_next)
        batch = len(state)
        # Fixed horizon: no state is terminal, so the shaping never drops h(s').
        return self.net(state, torch.zeros((batch, 1)), next_state, torch.zeros(batch))

    def update(self, expert: tuple[np.ndarray, np.ndarray], learner: tuple[np.ndarray, np.ndarray]) -> float:
        """One Adam step of binary cross-entropy on a batch of each: (phi(s), phi(s')) pairs; the loss."""
        import torch
        from imitation.util import networks

        labels = torch.cat([torch.ones(len(expert[0])), torch.zeros(len(learner[0]))])
        with networks.training(self.net):
            logits = self._logits(
                np.concatenate([expert[0], learner[0]]), np.concatenate([expert[1], learner[1]])
            )
            loss = torch.nn.functional.binary_cross_entropy_with_logits(logits, labels)
            self.optimiser.zero_grad()
            loss.backward()
            self.optimiser.step()
        return float(loss.item())

    def reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        """The learner's reward at the state reached, for goals of shape (..., 3): shape (...)."""
        import torch

        phi = self.feature_map(achieved_goal, desired_goal).astype(np.float32)
        flat = torch.as_tensor(phi.reshape(-1, self.feature_map.dim))
        with torch.no_grad():
            reward = self.reward_net(flat, torch.zeros((len(flat), 1)), flat, torch.zeros(len(flat)))
        return reward.numpy().reshape(phi.shape[:-1])

    def state_dict(self) -> dict[str, Any]:
        return self.net.state_dict()

    @classmethod
    def load(cls, path: Path, method: str, feature_map: FeatureMap, gamma: float) -> "Discriminator":
        """The discriminator whose state :meth:`state_dict` saved at ``path``; a missing or unreadable
        file is a :class:`UserError`."""
        import torch

        disc = cls(method, feature_map, gamma, seed=0)
        try:
            disc.net.load_state_dict(torch.load(path, weights_only=True))
        except (OSError, RuntimeError, ValueError, EOFError, pickle.UnpicklingError) as exc:
            raise UserError(
                f"cannot read the {method} discriminator {path} ({first_line(exc)}); "
                "rerun `irl peers --force`"
            ) from None
        return disc


@dataclass(frozen=True)
class SameLearnerSettings:
    """A same-learner adversarial method: ``method`` (one of :data:`SAME_LEARNER_METHODS`), the learner
    env steps between discriminator rounds and the discriminator's steps in each, and its seed."""

    method: str
    round_steps: int
    disc_updates: int
    seed: int


def _replayed_transitions(buffer: HerReplayBuffer, feature_map: FeatureMap) -> tuple[np.ndarray, np.ndarray]:
    """phi(s) and phi(s') of every transition of the buffer's finished episodes (those HER samples)."""
    stored = np.flatnonzero(buffer.ep_length[:, 0] > 0)
    phi = feature_map(
        buffer.observations["achieved_goal"][stored, 0], buffer.observations["desired_goal"][stored, 0]
    )
    phi_next = feature_map(
        buffer.next_observations["achieved_goal"][stored, 0], buffer.observations["desired_goal"][stored, 0]
    )
    return phi.astype(np.float32), phi_next.astype(np.float32)


def _batch(
    rng: np.random.Generator, pairs: tuple[np.ndarray, np.ndarray], size: int
) -> tuple[np.ndarray, np.ndarray]:
    rows = rng.integers(0, len(pairs[0]), size)
    return pairs[0][rows], pairs[1][rows]


def train_same_learner(
    settings: SameLearnerSettings,
    agent: AgentSettings,
    env: EnvSettings,
    demos: Episodes,
    feature_map: FeatureMap,
) -> tuple[BaseAlgorithm, Discriminator, dict[str, Any]]:
    """Train ``agent``'s learner for ``agent.timesteps`` env steps in ``env`` on the reward of a
    discriminator trained against ``demos``; return the model, the discriminator and the metrics."""
    if agent.timesteps < settings.round_steps:
        raise ValueError("the budget holds no discriminator round")
    disc = Discriminator(settings.method, feature_map, agent.gamma, settings.seed)
    expert = transition_features(feature_map, demos.achieved_goal, demos.desired_goal)
    vec_env = training_env(dataclasses.replace(env, reward_fn=disc.reward))
    model = build_model(agent, vec_env, env.seed, buffer_class=SampledRewards)
    assert isinstance(model, OffPolicyAlgorithm)
    rng = np.random.default_rng(settings.seed)
    losses: list[float] = []
    start = time.perf_counter()
    while model.num_timesteps < agent.timesteps:
        steps = min(settings.round_steps, agent.timesteps - model.num_timesteps)
        model.learn(total_timesteps=steps, reset_num_timesteps=False, progress_bar=False)
        learner = _replayed_transitions(model.replay_buffer, feature_map)  # type: ignore[arg-type]
        if len(learner[0]) == 0:
            continue  # no episode finished yet
        for _ in range(settings.disc_updates):
            size = agent.batch_size
            losses.append(disc.update(_batch(rng, expert, size), _batch(rng, learner, size)))
    wall = time.perf_counter() - start
    vec_env.close()
    if not weights_finite(model):
        raise NumericalError(
            f"{settings.method} training diverged (non-finite network weights); "
            "lower apprentice.learning_rate"
        )
    return (
        model,
        disc,
        {
            "learner": agent.learner,
            "timesteps": model.num_timesteps,
            "disc_updates": len(losses),
            "disc_loss_last_round": round(float(np.mean(losses[-settings.disc_updates :])), 4)
            if losses
            else None,
            "train_wall_s": round(wall, 3),
        },
    )
