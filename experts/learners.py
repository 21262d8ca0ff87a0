"""The learner classes: SB3's torch algorithms and sbx's JAX ports of them, behind one registry.

sbx (SB3's own JAX port) keeps SB3's ``learn`` loop, ``HerReplayBuffer`` and file format, and runs the
update as one jitted function; with ``train_freq`` > 1 it samples and runs that many gradient steps in
one call. Its models keep their networks as flax train states, not torch modules, so the few places
that touch weights (a warm start, the finite check, the behaviour digest, the greedy action) ask here.
JAX is imported only when an sbx learner is built or loaded.
"""

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import torch
from sb3_contrib import TQC
from stable_baselines3 import DDPG, SAC, TD3
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.td3.policies import MultiInputPolicy

from common.errors import UserError, first_line

BACKENDS = ("sb3", "sbx")
SB3_ALGOS = ("td3", "ddpg", "sac", "tqc")
SBX_ALGOS = ("td3", "sac", "tqc", "crossq")  # sbx 0.28 reads dict observations in these
#: In an sbx model's file: the SHA-256 of its networks' weights. SB3 keeps them in ``policy.pth``, whose
#: digest is the behaviour digest; sbx pickles the whole policy, whose bytes differ between equal networks.
NETWORKS_DIGEST = "networks.sha256"
#: Learners that explore by their policy's entropy: no action noise is added to them.
ENTROPY_ALGORITHMS = ("sac", "tqc", "crossq")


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


SB3_CLASSES: dict[str, type[OffPolicyAlgorithm]] = {"td3": _TD3, "ddpg": _DDPG, "sac": _SAC, "tqc": _TQC}


def _use_one_xla_thread() -> None:
    """One thread for XLA, as for torch: as fast for these small networks (two threads measured no
    faster) and no contention with the rollout workers. Must run before JAX starts its CPU backend."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "intra_op_parallelism_threads" not in flags:
        one = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
        os.environ["XLA_FLAGS"] = f"{flags} {one}".strip()


def _keep_compiled_updates(jax: Any) -> None:
    """JAX's persistent compilation cache: each new sbx model jits its update again (its apply functions
    are new objects), and each worker process would compile anew; the cache serves the same executable
    for the same program, so a second model of the same shapes costs a trace, not a compile. The cache
    changes no number. ``IRL_JAX_CACHE`` moves it; JAX's own ``JAX_COMPILATION_CACHE_DIR`` wins."""
    if jax.config.jax_compilation_cache_dir is None:
        default = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "apprentice-irl" / "jax"
        jax.config.update("jax_compilation_cache_dir", os.environ.get("IRL_JAX_CACHE", str(default)))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


class _NumpyActing:
    """sbx TD3 choosing its training actions with numpy instead of a jitted call.

    SB3's loop asks for one action per env step; for these small networks JAX's dispatch and the copy
    back cost more than the arithmetic (0.16 ms a call against numpy's 0.04 ms; docs/notebook.md). The
    actor's weights are copied to numpy once after each update. The action is sbx's: the same layers,
    tanh, then the action box; it agrees with sbx's jitted actor to float32 rounding.
    """

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, Any]:
        policy = self.policy  # type: ignore[attr-defined]
        flat, vectorized = policy.prepare_obs(observation)
        actions = self._numpy_actor()(flat).reshape((-1, *policy.action_space.shape))  # tanh: in [-1, 1]
        actions = policy.unscale_action(actions)
        return (actions if vectorized else actions.squeeze(axis=0)), state

    def _numpy_actor(self) -> Any:
        actor_state = self.policy.actor_state  # type: ignore[attr-defined]
        cached = getattr(self, "_numpy_cache", None)
        if cached is None or cached[0] is not actor_state:  # each update makes a new train state
            cached = (actor_state, _numpy_mlp(actor_state.params))
            self._numpy_cache = cached
        return cached[1]

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_numpy_cache"]  # type: ignore[misc]


def _numpy_mlp(params: Any) -> Any:
    """sbx's TD3 actor (Dense and ReLU layers, then Dense and tanh) as a numpy function."""
    dense = params["params"]
    layers = [
        (np.asarray(dense[f"Dense_{i}"]["kernel"]), np.asarray(dense[f"Dense_{i}"]["bias"]))
        for i in range(len(dense))
    ]

    def actor(x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float32)
        for kernel, bias in layers[:-1]:
            x = np.maximum(x @ kernel + bias, 0.0)
        kernel, bias = layers[-1]
        return np.tanh(x @ kernel + bias)

    return actor


def sbx_classes() -> dict[str, type[OffPolicyAlgorithm]]:
    """sbx's learners with the project's warm-up rule, built on first use (importing JAX takes seconds)."""
    global _SBX_CLASSES
    if _SBX_CLASSES is None:
        _use_one_xla_thread()
        import jax
        import sbx

        _keep_compiled_updates(jax)

        _SBX_CLASSES = {
            name: type(f"_Sbx{cls.__name__}", (*_mixins(name), cls), {"__module__": __name__})
            for name, cls in {
                "td3": sbx.TD3,
                "sac": sbx.SAC,
                "tqc": sbx.TQC,
                "crossq": sbx.CrossQ,
            }.items()
        }
        globals().update({cls.__name__: cls for cls in _SBX_CLASSES.values()})  # so pickles find them
    return _SBX_CLASSES


_SBX_CLASSES: dict[str, type[OffPolicyAlgorithm]] | None = None


def _mixins(algo: str) -> tuple[type, ...]:
    # TD3's actor is deterministic and of one known shape; the others sample from a distribution in JAX.
    return (_PolicyWarmup, _NumpyActing) if algo == "td3" else (_PolicyWarmup,)


def learner_class(backend: str, algo: str) -> type[OffPolicyAlgorithm]:
    """The class of ``algo`` in ``backend``; an unknown pair is a :class:`UserError`."""
    algos = {"sb3": SB3_ALGOS, "sbx": SBX_ALGOS}.get(backend)
    if algos is None:
        raise UserError(f"unknown learner backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    if algo not in algos:
        raise UserError(f"backend {backend} has no algorithm {algo!r}; choose one of {', '.join(algos)}")
    return SB3_CLASSES[algo] if backend == "sb3" else sbx_classes()[algo]


def learner_name(backend: str, algo: str, train_freq: int, steps: int) -> str:
    """How reports and stamps name a learner that takes ``steps`` gradient steps every ``train_freq`` env
    steps, e.g. ``sbx tqc + HER, 4 gradient steps every 4 env steps``."""
    if steps == train_freq == 1:
        return f"{backend} {algo} + HER, every step"
    env_steps = "env step" if train_freq == 1 else f"{train_freq} env steps"
    return f"{backend} {algo} + HER, {steps} gradient step{'s' * (steps > 1)} every {env_steps}"


def backend_and_algo(model: BaseAlgorithm) -> tuple[str, str]:
    """The registry's (backend, algo) of a built or loaded model."""
    if not is_jax(model):
        return "sb3", next(name for name, cls in SB3_CLASSES.items() if type(model) is cls)
    return "sbx", next(name for name, cls in sbx_classes().items() if type(model) is cls)


def is_jax(model: BaseAlgorithm) -> bool:
    return type(model).__module__ == __name__ and type(model).__name__.startswith("_Sbx")


def backend_of_file(module: str) -> str:
    """The backend that wrote a saved model, from its policy class's module."""
    return "sbx" if module.startswith("sbx.") else "sb3"


def policy_kwargs(backend: str, net_arch: tuple[int, ...]) -> dict[str, Any]:
    if backend == "sbx":
        return {"net_arch": list(net_arch)}
    # foreach: Adam's update in a few batched calls instead of one per tensor; the same arithmetic.
    return {"net_arch": list(net_arch), "optimizer_kwargs": {"foreach": True}}


def policy_class(backend: str, algo: str) -> Any:
    return _Policy if backend == "sb3" and algo in ("td3", "ddpg") else "MultiInputPolicy"


def _train_states(model: BaseAlgorithm) -> Iterator[tuple[str, Any]]:
    """An sbx policy's flax train states by name: ``actor_state`` and ``qf_state`` (TQC: ``qf1_state``,
    ``qf2_state``)."""
    for name, value in sorted(vars(model.policy).items()):
        if name.endswith("_state") and hasattr(value, "params") and hasattr(value, "apply_fn"):
            yield name, value


class NetworkMismatch(ValueError):
    """A saved model whose networks cannot go into the model built: its message says how they differ."""


def copy_networks(model: BaseAlgorithm, saved: BaseAlgorithm) -> None:
    """Put ``saved``'s actor and critics (and their targets) into ``model``; ``model``'s optimisers stay
    fresh. Networks of other shapes or of another backend raise :class:`NetworkMismatch`."""
    if is_jax(model) != is_jax(saved):
        theirs, mine = ("sbx", "sb3") if is_jax(saved) else ("sb3", "sbx")
        raise NetworkMismatch(f"networks of another backend ({theirs}, where {mine} is built)")
    if not is_jax(model):
        try:
            model.policy.load_state_dict(saved.policy.state_dict())
        except RuntimeError as exc:
            raise NetworkMismatch(f"other networks ({first_line(exc)})") from None
        return
    import jax

    for name, state in _train_states(model):
        source = getattr(saved.policy, name)
        # The weights, their targets and CrossQ's batch-norm statistics: what acting and bootstrapping read.
        keys = [key for key in ("params", "target_params", "batch_stats") if hasattr(state, key)]
        fields = {key: getattr(source, key) for key in keys}
        for key, value in fields.items():
            shapes = (
                jax.tree_util.tree_map(np.shape, getattr(state, key)),
                jax.tree_util.tree_map(np.shape, value),
            )
            if shapes[0] != shapes[1]:
                raise NetworkMismatch(
                    f"other networks ({name}.{key}: {shapes[1]} where {shapes[0]} is built)"
                )
        setattr(model.policy, name, state.replace(**fields))


def weights_finite(model: BaseAlgorithm) -> bool:
    if not is_jax(model):
        return all(bool(torch.isfinite(p).all()) for p in model.policy.parameters())
    import jax

    leaves = jax.tree_util.tree_leaves([state.params for _, state in _train_states(model)])
    return all(bool(np.isfinite(np.asarray(leaf)).all()) for leaf in leaves)


def network_bytes(model: BaseAlgorithm) -> bytes:
    """An sbx model's actor and critic weights as bytes: equal networks, equal bytes (SB3's are in its
    file's ``policy.pth``)."""
    import jax

    leaves = jax.tree_util.tree_leaves([state.params for _, state in _train_states(model)])
    return b"".join(np.asarray(leaf).tobytes() for leaf in leaves)


def greedy_actions(policy: Any, obs: dict[str, np.ndarray]) -> np.ndarray:
    """The deterministic action of an sbx policy for a batch of dict observations, in its action box."""
    flat, _ = policy.prepare_obs(obs)
    actions = np.asarray(policy._predict(flat, deterministic=True), dtype=np.float32)
    return policy.unscale_action(np.clip(actions, -1.0, 1.0))


def critic_values(model: BaseAlgorithm, obs: dict[str, np.ndarray], actions: np.ndarray) -> np.ndarray:
    """The model's own estimate of the return of each row's action (in its action box) from its
    observation: the mean over its critics, and over TQC's quantiles, as its actor's loss reads them."""
    policy: Any = model.policy
    scaled = policy.scale_action(np.asarray(actions, dtype=np.float32))
    if not is_jax(model):
        observation, _ = policy.obs_to_tensor(obs)
        with torch.no_grad():
            values = policy.critic(observation, torch.as_tensor(scaled))
        if isinstance(values, tuple):  # TD3, DDPG, SAC: one (n, 1) per critic; TQC: (n, critics, quantiles)
            values = torch.cat(values, dim=1)
        return values.reshape(len(scaled), -1).mean(dim=1).numpy()
    import jax

    flat, _ = policy.prepare_obs(obs)
    rngs = {"dropout": jax.random.PRNGKey(0)}  # no learner here sets a dropout rate
    per_critic = []
    for name, state in _train_states(model):
        if not name.startswith("qf"):
            continue
        if hasattr(state, "batch_stats"):  # CrossQ: batch norm, with its running statistics
            variables = {"params": state.params, "batch_stats": state.batch_stats}
            out = np.asarray(state.apply_fn(variables, flat, scaled, rngs=rngs, train=False))
        else:
            out = np.asarray(state.apply_fn(state.params, flat, scaled, rngs=rngs))
        # TD3, SAC, CrossQ: (critics, n, 1), all critics in one state; TQC: (n, quantiles) per critic
        per_critic.append(out.mean(axis=(0, 2)) if out.ndim == 3 else out.mean(axis=1))
    return np.mean(per_critic, axis=0).astype(np.float32)
