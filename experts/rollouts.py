"""Rolling policies out for exactly T steps on chosen reset seeds, many envs in lockstep."""

import atexit
import multiprocessing
import os
import sys
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import torch
from tqdm import tqdm

from experts.envs import (
    PLAIN,
    TRUE_REWARD,
    TRUE_SUCCESS,
    EnvSettings,
    EnvVariant,
    GoalFilter,
    count_env_steps,
    make_env,
)
from experts.episodes import Episodes
from experts.filming import Camera, film_episode
from experts.policies import PolicySpec
from experts.seeding import Stream


class _LockstepEnvs:
    """``n_envs`` envs of one process, stepped in lockstep with batched policy inference."""

    def __init__(
        self, env_id: str, horizon: int, n_envs: int, goal_ok: GoalFilter | None, variant: EnvVariant
    ) -> None:
        self.horizon = horizon
        self.envs = [
            make_env(EnvSettings(env_id, horizon, Stream.EVALUATION, i, goal_ok=goal_ok, variant=variant))
            for i in range(n_envs)
        ]

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def run_chunk(self, spec: PolicySpec, seeds: np.ndarray, chunk: int) -> Episodes:
        policy = spec.build(chunk, like=self.envs[0])
        envs, T = self.envs[: len(seeds)], self.horizon
        frames = [env.reset(seed=int(s))[0] for env, s in zip(envs, seeds, strict=True)]
        obs = {k: [np.stack([f[k] for f in frames])] for k in frames[0]}
        actions, rewards, successes = [], [], []
        for _ in range(T):
            batch = {k: v[-1] for k, v in obs.items()}
            action = np.asarray(policy(batch), dtype=np.float32)
            steps = [env.step(a) for env, a in zip(envs, action, strict=True)]
            for k in obs:
                obs[k].append(np.stack([s[0][k] for s in steps]))
            actions.append(action)
            rewards.append([s[4][TRUE_REWARD] for s in steps])
            successes.append([s[4][TRUE_SUCCESS] for s in steps])
        return Episodes(
            observation=np.stack(obs["observation"], axis=1),
            achieved_goal=np.stack(obs["achieved_goal"], axis=1),
            desired_goal=np.stack(obs["desired_goal"], axis=1),
            action=np.stack(actions, axis=1),
            true_reward=np.asarray(rewards, dtype=np.float64).T,
            success=np.asarray(successes, dtype=bool).T,
            seeds=np.asarray(seeds, dtype=np.int64),
        )

    def film(self, spec: PolicySpec, seed: int, camera: Camera) -> np.ndarray:
        policy = spec.build(0, like=self.envs[0])
        return film_episode(self.envs[0], policy, seed, self.horizon, camera)


_WORKER: _LockstepEnvs | None = None


def _start_worker(
    env_id: str, horizon: int, n_envs: int, goal_ok: GoalFilter | None, variant: EnvVariant
) -> None:
    global _WORKER
    # A worker's results are written to its pipe as each chunk ends; at exit nothing is left to keep,
    # so skip the interpreter's teardown of torch and the simulator (about a second per stage).
    atexit.register(os._exit, 0)
    torch.set_num_threads(1)
    _WORKER = _LockstepEnvs(env_id, horizon, n_envs, goal_ok, variant)


def _worker_ready() -> None:
    """A task that only makes the pool start a worker (which builds its envs on start)."""


def _worker_chunk(spec: PolicySpec, seeds: np.ndarray, chunk: int) -> Episodes:
    assert _WORKER is not None, "worker process was not initialised"
    return _WORKER.run_chunk(spec, seeds, chunk)


def _worker_film(spec: PolicySpec, seed: int, camera: Camera) -> np.ndarray:
    assert _WORKER is not None, "worker process was not initialised"
    return _WORKER.film(spec, seed, camera)


class RolloutRunner:
    """Rolls policies out for exactly T steps on given reset seeds: the feature-expectation estimator.

    Episodes are cut into chunks of ``n_envs``; each chunk runs in lockstep on ``n_envs`` envs with one
    batched policy call per step. With ``workers > 1`` the chunks are spread over that many processes,
    each with its own envs. Results depend only on the seeds and the policy, not on ``workers``.
    With ``goal_ok`` (picklable) the envs draw only the goals it accepts; ``variant`` is the envs' (joint
    angles in the observation, drawn starts: see :class:`experts.envs.EnvVariant`). A ``shared`` runner serves
    several users in turn: leaving a ``with`` block keeps its workers, and its owner calls ``close``.
    """

    def __init__(
        self,
        env_id: str,
        horizon: int,
        n_envs: int = 8,
        workers: int = 1,
        goal_ok: GoalFilter | None = None,
        shared: bool = False,
        variant: EnvVariant = PLAIN,
    ) -> None:
        self.env_id, self.horizon, self.n_envs, self.workers = env_id, horizon, n_envs, workers
        self.goal_ok, self.shared, self.variant = goal_ok, shared, variant
        self._local: _LockstepEnvs | None = None
        self._pool: ProcessPoolExecutor | None = None

    def close(self) -> None:
        if self._local is not None:
            self._local.close()
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
        self._local = self._pool = None

    def __enter__(self) -> "RolloutRunner":
        return self

    def start(self) -> None:
        """Start the worker processes now, without waiting for them (else the first rollout starts them):
        they import the simulator and build their envs while the caller does other work (trains)."""
        if self.workers > 1:
            for _ in range(self.workers):
                self._worker_pool().submit(_worker_ready)

    def __exit__(self, *exc: object) -> None:
        if not self.shared:
            self.close()

    def run(self, spec: PolicySpec, seeds: np.ndarray) -> Episodes:
        """Roll the policy ``spec`` describes out once per reset seed in ``seeds``.

        A progress bar counts the episodes on a terminal; elsewhere (logs, CI) nothing is drawn.
        """
        chunks = [seeds[i : i + self.n_envs] for i in range(0, len(seeds), self.n_envs)]
        bar = tqdm(
            total=len(seeds), unit="episode", desc="rollouts", leave=False, disable=not sys.stderr.isatty()
        )
        parts = []
        with bar:
            for part in self._chunks(spec, chunks):
                parts.append(part)
                bar.update(len(part))
        return Episodes.concatenate(parts)

    def film(self, shots: list[tuple[PolicySpec, int]], camera: Camera) -> list[np.ndarray]:
        """The frames of each (policy, reset seed) episode of ``shots`` (see :mod:`experts.filming`), the
        episodes spread over the workers."""
        if self.workers <= 1:
            return [self._local_envs().film(spec, seed, camera) for spec, seed in shots]
        films = list(self._worker_pool().map(_worker_film, *zip(*shots, strict=True), [camera] * len(shots)))
        count_env_steps(len(films) * self.horizon)  # taken in a worker: count them here
        return films

    def _local_envs(self) -> _LockstepEnvs:
        if self._local is None:
            self._local = _LockstepEnvs(self.env_id, self.horizon, self.n_envs, self.goal_ok, self.variant)
        return self._local

    def _chunks(self, spec: PolicySpec, chunks: list[np.ndarray]) -> Iterator[Episodes]:
        """The episodes of each chunk, in order, as they finish."""
        if self.workers <= 1:
            local = self._local_envs()
            yield from (local.run_chunk(spec, c, i) for i, c in enumerate(chunks))
        else:
            pool = self._worker_pool()
            for part in pool.map(_worker_chunk, [spec] * len(chunks), chunks, range(len(chunks))):
                count_env_steps(len(part) * part.horizon)  # taken in a worker: count them here
                yield part

    def _worker_pool(self) -> ProcessPoolExecutor:
        if self._pool is None:
            self._pool = ProcessPoolExecutor(
                self.workers,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=_start_worker,
                initargs=(self.env_id, self.horizon, self.n_envs, self.goal_ok, self.variant),
            )
        return self._pool
