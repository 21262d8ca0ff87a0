"""The two steps the IRL loop calls, on the Panda arm: train an apprentice on r = w.phi, estimate a
policy's mu. What one method finishes, another with the same inputs takes from :class:`SharedWork`."""

import dataclasses
import shutil
import time
from pathlib import Path
from typing import Any

import numpy as np

from common.errors import UserError
from common.files import read_json, to_json
from experts.episodes import Episodes, load_episodes
from experts.policies import PolicySpec, Random, Saved, behaviour_digest
from experts.seeding import Stream, apprentice_seed, derived_seed, episode_seeds
from experts.training import EarlyStop, save_model, train
from features import FeatureExpectations, LinearReward, estimate_feature_expectations
from irl.config import Config
from irl.maths.shortfall import Shortfall, shortfall
from irl.pipeline.freshness import Log
from irl.pipeline.iteration_store import IterationStore
from irl.pipeline.rundir import APPRENTICE_MODEL, MU_EPISODES
from irl.pipeline.shared_work import SharedWork
from irl.pipeline.wiring import agent_settings, env_settings, feature_map_of, features_of, rollout_runner

CHECK_SALT = 1_000_000  # the extension rounds' check rollouts: above any iteration index, the mu salts


class ApprenticeSteps:
    """``train_apprentice`` and ``estimate_mu`` of one method's loop; models wait in the store's
    staging folders until their iteration is committed."""

    def __init__(
        self,
        config: Config,
        method: str,
        expert: tuple[np.ndarray, np.ndarray],
        store: IterationStore,
        log: Log,
    ) -> None:
        """``expert``: mu_E and its standard error."""
        self.config, self.method, self.store, self.log = config, method, store, log
        self.mu_expert, self.mu_expert_stderr = expert
        self.feature_map = feature_map_of(config)
        self.reuse = min(config.apprentice.reuse_episodes, config.irl.mu_episodes)
        self.demos = self._demonstrations()
        replayed = self.reuse + (0 if self.demos is None else len(self.demos))
        if replayed * config.run.horizon > config.apprentice.buffer_size:
            raise UserError(
                f"apprentice.reuse_episodes + demo_episodes = {replayed} episodes of {config.run.horizon} "
                f"steps do not fit apprentice.buffer_size = {config.apprentice.buffer_size}; lower them or "
                "raise buffer_size"
            )
        self.scratch = agent_settings(config.apprentice, config.features.gamma)
        self.warm = dataclasses.replace(self.scratch, timesteps=config.apprentice.warm_start_timesteps)
        self.runner = rollout_runner(config, demo_goals=True)  # mu on the goals mu_E was measured on
        self.apprentice_mus: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # index: (mu, its stderr)
        self.shared: SharedWork | None = None  # set by the stage once the inputs are known

    def _say(self, message: str) -> None:
        self.log(f"learn {self.method}: {message}")

    def train_apprentice(self, index: int, w: np.ndarray) -> dict[str, Any]:
        """Train apprentice ``index`` on r = w.phi; its model waits in the iteration's staging folder.

        Another method that reached the same w with the same parent (both start from mu_E - mu^(0)) has
        trained this very apprentice already: its model and metrics are taken from the shared work. The
        unit w is compared to 6 decimals: the max-margin solver returns mu_E - mu^(0) to about 1e-8, and
        the learner stores rewards as float32.
        """
        assert self.shared is not None
        reward = LinearReward.for_apprentice(self.feature_map, w)
        parent = self.warm_start_parent(w)
        model_file = self.store.staged_model(index)
        parent_model = None if parent is None else self.store.model(parent)
        shared = self.shared.entry(
            "apprentice",
            index=index,
            w=np.round(reward.w, 6).tolist(),
            parent=None if parent_model is None else behaviour_digest(parent_model),
        )
        if (shared / "metrics.json").is_file():
            shutil.copyfile(shared / APPRENTICE_MODEL, model_file)
            self._say(f"iteration {index}: the same apprentice as another method's; reused")
            done = read_json(shared / "metrics.json", "shared apprentice", "learn --force")
            return {**done, "shared": True}
        origin = "from scratch" if parent is None else f"warm from apprentice {parent}"
        self._say(f"iteration {index}: training {origin} on w = {np.round(reward.w, 3).tolist()}")
        seed = apprentice_seed(self.config.run.seed, index)
        model, metrics = train(
            self.scratch if parent is None else self.warm,
            env_settings(self.config, Stream.APPRENTICE_TRAIN, seed, reward_fn=reward),
            init_from=parent_model,
            early_stop=self.early_stop(reward),
            replay=self.replayed_episodes(from_scratch=parent is None),
        )
        if metrics["stopped_early"]:
            self._say(f"iteration {index}: matched the expert under w after {metrics['timesteps']} env steps")
        save_model(model, model_file)
        metrics = self.extend_while_short(index, reward, model_file, metrics)
        result = {
            **metrics,
            "seed": seed,
            "reward_w": reward.w.tolist(),
            "reward_offset": reward.offset,
            "warm_start_from": parent,
        }
        SharedWork.publish(shared, {"metrics.json": to_json(result)}, {APPRENTICE_MODEL: model_file})
        return {**result, "shared": False}

    def extend_while_short(
        self, index: int, reward: LinearReward, model_file: Path, metrics: dict[str, Any]
    ) -> dict[str, Any]:
        """Up to ``extend_rounds`` rounds of ``warm_start_timesteps`` more env steps, each warm from the
        apprentice itself, while its shortfall under its own w exceeds noise and ``stop_gap``.

        Why: under a w that weighs reaching at a fiftieth of the style, the warm start's budget leaves
        an apprentice that keeps the style and seldom reaches, far short of the expert, where four times
        the steps reach on every episode (notebook, 2026-12-21). The check rolls out on seeds of its own,
        so the mu the loop then estimates is not the one that ended the rounds.
        """
        rounds = self.config.apprentice.extend_rounds
        if rounds == 0:
            return metrics
        found = self.check_shortfall(index, 0, reward, model_file)
        checks = [found.value]
        done = 0
        while done < rounds and found.exceeds(self.config.apprentice.stop_gap):
            done += 1
            self._say(
                f"iteration {index}: short of the expert under w by {found.value:.4f} "
                f"(+/- {found.stderr:.4f}); round {done} of {rounds} more"
            )
            model, more = train(
                self.warm,
                env_settings(
                    self.config,
                    Stream.APPRENTICE_TRAIN,
                    derived_seed(self.config.run.seed, index, f"round {done}"),
                    reward_fn=reward,
                ),
                init_from=model_file,
                replay=self.replayed_episodes(from_scratch=False),
            )
            save_model(model, model_file)
            metrics = {
                **metrics,
                "timesteps": metrics["timesteps"] + more["timesteps"],
                "train_wall_s": round(metrics["train_wall_s"] + more["train_wall_s"], 3),
            }
            found = self.check_shortfall(index, done, reward, model_file)
            checks.append(found.value)
        return {**metrics, "extend_rounds": done, "check_shortfalls": checks}

    def check_shortfall(self, index: int, round_: int, reward: LinearReward, model_file: Path) -> Shortfall:
        """The shortfall of the model in ``model_file`` under ``reward``, from check rollouts: the mu
        stream's seeds under a salt no mu estimate uses."""
        _, estimate = self._roll_out(Saved(model_file), salt=CHECK_SALT + 1000 * index + round_)
        return shortfall(reward.w, self.mu_expert, self.mu_expert_stderr, estimate.mu, estimate.stderr)

    def _roll_out(self, policy: PolicySpec, salt: int) -> tuple[Episodes, FeatureExpectations]:
        """``irl.mu_episodes`` episodes of ``policy`` on the mu stream's seeds under ``salt``, and its mu."""
        seeds = episode_seeds(
            Stream.MU_ROLLOUTS, self.config.run.seed, self.config.irl.mu_episodes, salt=salt
        )
        episodes = self.runner.run(policy, seeds)
        features = features_of(episodes, self.feature_map)
        return episodes, estimate_feature_expectations(features, self.config.features.gamma)

    def estimate_mu(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """mu and its standard error of policy ``index`` (0: uniform random) from fresh rollouts, or from
        the shared work when another method has rolled out the same policy on the same seeds."""
        assert self.shared is not None
        run = self.config.run
        pending, model_file = self.store.staging(index), self.store.staged_model(index)
        policy: PolicySpec = Random((run.seed, Stream.MU_ROLLOUTS)) if index == 0 else Saved(model_file)
        shared = self.shared.entry(
            "mu", index=index, policy="random" if index == 0 else behaviour_digest(model_file)
        )
        if (shared / "mu.json").is_file():
            record = read_json(shared / "mu.json", "shared mu", "learn --force")
            pending.mu_wall_s = 0.0
            pending.mu_episodes = load_episodes(shared / MU_EPISODES, "rerun `irl learn --force`")
            return np.asarray(record["mu"]), np.asarray(record["stderr"])
        started = time.perf_counter()
        episodes, estimate = self._roll_out(policy, salt=index)
        pending.mu_wall_s = round(time.perf_counter() - started, 3)
        pending.mu_episodes = episodes
        record = {"mu": estimate.mu.tolist(), "stderr": estimate.stderr.tolist()}
        SharedWork.publish(shared, {"mu.json": to_json(record)}, arrays={MU_EPISODES: episodes.arrays()})
        return estimate.mu, estimate.stderr

    def warm_start_parent(self, w: np.ndarray) -> int | None:
        """The earlier apprentice a warm start begins from (:func:`warm_start_parent`), if they are on."""
        if not self.config.apprentice.warm_start or not self.apprentice_mus:
            return None
        return warm_start_parent(
            self.config.apprentice.warm_start_from, w, self.apprentice_mus, self.mu_expert
        )

    def early_stop(self, reward: LinearReward) -> EarlyStop | None:
        """Stop once the apprentice's recent episodes are within ``stop_gap`` of the expert under w."""
        gap, gamma = self.config.apprentice.stop_gap, self.config.features.gamma
        if gap <= 0:
            return None
        return EarlyStop(
            self.config.apprentice.stop_episodes,
            lambda achieved, desired: reward.gap_to(self.mu_expert, achieved, desired, gamma) <= gap,
        )

    def replayed_episodes(self, from_scratch: bool) -> Episodes | None:
        """The episodes that start an apprentice's buffer: iteration 0's random ones for an apprentice
        trained from scratch (a warm one starts from a policy that already moves), then the
        demonstrations for every apprentice when ``demo_episodes`` asks for them."""
        parts = [] if self.demos is None else [self.demos]
        if from_scratch and self.reuse > 0:
            random = self.store.paths.mu_episodes(self.store.method, 0)
            parts.insert(0, load_episodes(random, "rerun with `irl learn --force`").take(slice(self.reuse)))
        return Episodes.concatenate(parts) if parts else None

    def _demonstrations(self) -> Episodes | None:
        """The first ``demo_episodes`` demonstrations, or None when no apprentice replays them."""
        wanted = self.config.apprentice.demo_episodes
        if wanted == 0:
            return None
        demos = load_episodes(self.store.paths.demos, "rerun `irl demos --force`")
        return demos.take(slice(wanted))


def warm_start_parent(
    rule: str, w: np.ndarray, apprentices: dict[int, tuple[np.ndarray, np.ndarray]], mu_expert: np.ndarray
) -> int:
    """Of the earlier apprentices (index: (mu, its stderr)), the one whose mu scores best under the new w
    (w . mu_j); by the rule ``nearest-of-best``, of those whose score is within twice the standard error
    of its difference to the best, the one whose mu is nearest mu_E.

    Why the second: max-margin's w scores the apprentices that bound it alike (to 1e-10 under a w that
    weighs reaching little: one that never reaches and one that reaches straight through the style), so
    "best" picks among them by rounding; this picks the one nearest the expert's behaviour on purpose.
    """
    scores = {j: (float(w @ mu), float(np.sqrt(w**2 @ se**2))) for j, (mu, se) in apprentices.items()}
    best = max(scores, key=lambda j: scores[j][0])
    if rule == "best":
        return best
    top, top_se = scores[best]
    tied = [j for j, (score, se) in scores.items() if score >= top - 2 * np.hypot(se, top_se)]
    return min(tied, key=lambda j: float(np.linalg.norm(mu_expert - apprentices[j][0])))
