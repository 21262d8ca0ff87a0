"""The training ceiling: the TD3 update of the learner's own network shapes in plain torch, on random
batches, with nothing around it (no replay buffer, no HER relabelling, no SB3 bookkeeping).

It is what one gradient step of :func:`experts.training.train` costs at the least, so ``irl bench`` can
state the SB3 + HER step as a fraction of it, measured in the same process.
"""

import copy
import time

import torch
from torch import nn

from experts.training import AgentSettings


def _mlp(inputs: int, hidden: tuple[int, ...], outputs: int, out: nn.Module | None = None) -> nn.Sequential:
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(inputs, width), nn.ReLU()]
        inputs = width
    layers.append(nn.Linear(inputs, outputs))
    if out is not None:
        layers.append(out)
    return nn.Sequential(*layers)


class PlainTD3:
    """Actor, twin critics and their Polyak targets as SB3's TD3 builds them for a Dict observation
    flattened to ``obs_dim``; :meth:`step` is one update (the actor every ``policy_delay`` steps)."""

    def __init__(self, settings: AgentSettings, obs_dim: int, act_dim: int, seed: int = 0) -> None:
        torch.manual_seed(seed)
        hidden = tuple(settings.net_arch)
        self.actor = _mlp(obs_dim, hidden, act_dim, nn.Tanh())
        self.critics = nn.ModuleList([_mlp(obs_dim + act_dim, hidden, 1) for _ in range(2)])
        self.actor_target, self.critics_target = copy.deepcopy(self.actor), copy.deepcopy(self.critics)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=settings.learning_rate)
        self.critic_opt = torch.optim.Adam(self.critics.parameters(), lr=settings.learning_rate)
        self.settings, self.obs_dim, self.act_dim, self.updates = settings, obs_dim, act_dim, 0

    def step(self, batch: dict[str, torch.Tensor], policy_delay: int = 2) -> None:
        gamma, tau = self.settings.gamma, self.settings.tau
        obs, action, reward, next_obs, done = (
            batch[k] for k in ("obs", "action", "reward", "next_obs", "done")
        )
        with torch.no_grad():
            noise = (torch.randn_like(action) * 0.2).clamp(-0.5, 0.5)
            next_action = (self.actor_target(next_obs) + noise).clamp(-1.0, 1.0)
            pair = torch.cat([next_obs, next_action], dim=1)
            next_q = torch.min(*(critic(pair) for critic in self.critics_target))
            target = reward + (1.0 - done) * gamma * next_q
        pair = torch.cat([obs, action], dim=1)
        loss = sum(nn.functional.mse_loss(critic(pair), target) for critic in self.critics)
        self.critic_opt.zero_grad()
        loss.backward()  # type: ignore[union-attr]
        self.critic_opt.step()
        self.updates += 1
        if self.updates % policy_delay:
            return
        actor_loss = -self.critics[0](torch.cat([obs, self.actor(obs)], dim=1)).mean()
        self.actor_opt.zero_grad()
        actor_loss.backward()
        self.actor_opt.step()
        with torch.no_grad():
            for net, target_net in ((self.actor, self.actor_target), (self.critics, self.critics_target)):
                for p, tp in zip(net.parameters(), target_net.parameters(), strict=True):
                    tp.mul_(1 - tau).add_(p, alpha=tau)

    def random_batch(self, generator: torch.Generator) -> dict[str, torch.Tensor]:
        n = self.settings.batch_size
        return {
            "obs": torch.randn(n, self.obs_dim, generator=generator),
            "action": torch.rand(n, self.act_dim, generator=generator) * 2 - 1,
            "reward": -torch.rand(n, 1, generator=generator),
            "next_obs": torch.randn(n, self.obs_dim, generator=generator),
            "done": torch.zeros(n, 1),
        }


def plain_step_ms(settings: AgentSettings, obs_dim: int, act_dim: int, steps: int) -> float:
    """Milliseconds per plain-torch TD3 update, averaged over ``steps`` after a short warm-up."""
    torch.set_num_threads(1)
    td3, generator = PlainTD3(settings, obs_dim, act_dim), torch.Generator().manual_seed(0)
    batches = [td3.random_batch(generator) for _ in range(8)]
    for i in range(10):
        td3.step(batches[i % len(batches)])
    start = time.perf_counter()
    for i in range(steps):
        td3.step(batches[i % len(batches)])
    return 1000 * (time.perf_counter() - start) / steps
