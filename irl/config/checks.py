"""Checks across sections: a style its feature map can express, goals a region leaves, fine-tune settings
that agree, something for `irl peers` to train."""

import numpy as np

from common.errors import UserError
from features.maps import MAP_STYLE, READABLE_ENVS
from features.styles import GOAL_HIGH, GOAL_LOW
from irl.config.sections import (
    ENTROPY_ALGORITHMS,
    JOINT_CONTROL_ENVS,
    LEARNER_ALGOS,
    SAME_LEARNER_METHODS,
    Config,
)


def check_across_sections(config: Config, source: str) -> None:
    """Every check that reads more than one section; a problem raises :class:`UserError`."""
    _check_style(config, source)
    _check_goals(config, source)
    _check_fine_tune(config, source)
    _check_learners(config, source)
    _check_same_learner_peers(config, source)
    if not config.peers.methods and not config.peers.yardstick:
        raise UserError(
            f"{source}: peers.methods is empty and peers.yardstick false: `irl peers` has nothing to train"
        )


def _check_learners(config: Config, source: str) -> None:
    """Each learner's algorithm exists in its backend: sbx has no DDPG for dict observations, SB3 no
    CrossQ. The transfer agents use [apprentice] backend with [transfer] algo (and joint_algo); an entropy
    target or starting coefficient in joint control needs a learner there that has one, and a hold margin
    needs the hold."""
    apprentice_backend = ("apprentice.backend", config.apprentice.backend)
    pairs = [
        ("apprentice.algo", config.apprentice.algo, *apprentice_backend),
        ("transfer.algo", config.transfer.algo, *apprentice_backend),
    ]
    if config.transfer.joint_algo:
        pairs.append(("transfer.joint_algo", config.transfer.joint_algo, *apprentice_backend))
    if config.expert.algo != "scripted":
        pairs.append(("expert.algo", config.expert.algo, "expert.backend", config.expert.backend))
    for algo_key, algo, backend_key, backend in pairs:
        if algo not in LEARNER_ALGOS[backend]:
            other = next(b for b, algos in LEARNER_ALGOS.items() if algo in algos)
            raise UserError(
                f"{source}: {algo_key} = {algo!r} is not a learner of {backend_key} = {backend!r} (it has "
                f"{', '.join(LEARNER_ALGOS[backend])}); set {backend_key} = {other!r} or another algo"
            )
    joint = config.transfer.learner_in(JOINT_CONTROL_ENVS[0])
    entropy_keys = {
        "target_entropy_per_dim": "an entropy target",
        "initial_entropy_coef": "an entropy coefficient",
    }
    for key, what in entropy_keys.items():
        if joint[key] != -1.0 and (joint_algo := joint["algo"]) not in ENTROPY_ALGORITHMS:
            raise UserError(
                f"{source}: transfer.joint_{key} is {what}, and {joint_algo!r}, the learner in joint "
                f"control, has none; set transfer.joint_algo to one of {', '.join(ENTROPY_ALGORITHMS)} or "
                "leave it at -1"
            )
    if joint["hold_margin"] and not joint["hold"]:
        raise UserError(
            f"{source}: transfer.joint_hold_margin = {joint['hold_margin']:g} is a margin of joint_hold, "
            "which is off; set transfer.joint_hold = true or leave the margin at 0"
        )


def _check_same_learner_peers(config: Config, source: str) -> None:
    """gail-her and airl-her: a round holds a finished episode, and the budget at least one round (else
    the discriminator never learns and its reward is its random start)."""
    cfg, horizon = config.peers, config.run.horizon
    if not set(cfg.methods) & set(SAME_LEARNER_METHODS):
        return
    if cfg.her_round < horizon:
        raise UserError(
            f"{source}: peers.her_round = {cfg.her_round} ends before the first episode does (run.horizon = "
            f"{horizon}): the discriminator would have nothing of the learner's; set it >= {horizon}"
        )
    if cfg.her_timesteps < cfg.her_round:
        raise UserError(
            f"{source}: peers.her_timesteps = {cfg.her_timesteps} is below one discriminator round "
            f"(peers.her_round = {cfg.her_round}): its reward would never be trained; raise it or lower "
            "peers.her_round"
        )


def _check_fine_tune(config: Config, source: str) -> None:
    """The fine-tune settings agree: the fine-tunes alone (fresh = false) need fine_tune on; a given
    fine-tune source is one env's agent, read only with fine_tune on (the file itself is checked by the
    transfer stage, before any training)."""
    cfg = config.transfer
    if not cfg.fresh and not cfg.fine_tune:
        raise UserError(
            f"{source}: transfer.fresh = false leaves only the fine-tunes, and transfer.fine_tune = false "
            "trains none; set transfer.fine_tune = true or transfer.fresh = true"
        )
    if not cfg.fine_tune_from:
        return
    if not cfg.fine_tune:
        raise UserError(
            f"{source}: transfer.fine_tune_from is read only with transfer.fine_tune = true; set it"
        )
    if len(cfg.envs) != 1:
        raise UserError(
            f"{source}: transfer.fine_tune_from is an agent of one env, and transfer.envs = {cfg.envs}; "
            "list that env alone"
        )


def _check_goals(config: Config, source: str) -> None:
    """A goal region must hold goals (with the style's filter); transfer envs must be readable by phi."""
    keep = config.demo_goal_filter()
    if config.demo_region is not None and config.demos.imported:
        raise UserError(
            f"{source}: demos.goal_region draws the expert's demonstration goals, and demos.source = "
            f"{config.demos.source!r} imports them; set one of them back (goal_region = 'none')"
        )
    if config.demo_region is not None:
        goals = np.random.default_rng(0).uniform(GOAL_LOW, GOAL_HIGH, size=(2000, 3))
        share = float(np.mean([bool(keep(g)) for g in goals]))
        if share < 0.01:
            raise UserError(
                f"{source}: demos.goal_region = {config.demos.goal_region!r} leaves (almost) no goal of the "
                "workspace (x and y in [-0.15, 0.15], z in [0, 0.3] m) for the demonstrations; widen it"
            )
    for env in config.transfer.envs:
        if env not in READABLE_ENVS:
            raise UserError(
                f"{source}: transfer.envs: feature map {config.features.map!r} reads the end-effector's "
                f"offset to a goal, and the goal space of {env!r} is not that (or it is no panda-gym "
                f"env); use envs of {', '.join(READABLE_ENVS)}"
            )


def _check_style(config: Config, source: str) -> None:
    """A style needs a feature map that can express it and a geometry an expert can keep."""
    style, feature_map = config.expert.style, config.features.map
    if not config.run_style.active:
        return
    if MAP_STYLE.get(feature_map) != style:
        needed = next(m for m, s in MAP_STYLE.items() if s == style)
        raise UserError(
            f"{source}: features.map = {feature_map!r} cannot express expert.style = {style!r}; "
            f"use features.map = {needed!r}"
        )
    problem = config.run_style.feasibility_problem()
    if problem is not None:
        raise UserError(f"{source}: {problem}")
