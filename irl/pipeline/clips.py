"""Filming the report's clips: the first ``[report] videos`` evaluation episodes of each policy, played
again in the simulator with its camera on (:mod:`experts.filming`).

A clip replays an evaluated episode: same reset seed, same deterministic policy, and for a mixture the
apprentice the evaluation drew for that episode (:func:`irl.pipeline.evaluate.mixture_choice`).
"""

import numpy as np

from experts.filming import Camera
from experts.policies import Cloned, PolicySpec, Saved
from experts.seeding import Stream, episode_seeds
from irl.config import Config
from irl.pipeline.evaluate import mixture_choice
from irl.pipeline.records import expert_policy
from irl.pipeline.rundir import RunPaths
from irl.pipeline.schemas import HistoryRecord
from irl.pipeline.wiring import rollout_runner


def shots(
    config: Config, paths: RunPaths, histories: dict[str, HistoryRecord]
) -> dict[str, list[PolicySpec]]:
    """Per filmed policy (the expert unless imported, BC, task-only in a style run, each mixture), the policy
    that plays each of its first ``[report] videos`` evaluation episodes."""
    count = config.report.videos
    played: dict[str, list[PolicySpec]] = {}
    if not config.demos.imported:  # imported demonstrations have no expert to film
        played["expert"] = [expert_policy(config, paths)] * count
    played["bc"] = [Cloned(paths.bc_policy)] * count
    if config.run_style.active:
        played["task-only"] = [Saved(paths.task_only_model)] * count
    for method, history in histories.items():
        mixture = history.mixture
        choice = mixture_choice(config, method, np.asarray(mixture.lam))[:count]
        played[f"{method}/mixture"] = [
            Saved(paths.apprentice_model(method, mixture.indices[int(j)])) for j in choice
        ]
    return played


def camera_of(config: Config) -> Camera:
    """The clips' camera; in an ``avoid`` run it shows the keep-out zone."""
    style = config.run_style
    if style.name != "avoid":
        return Camera()
    geometry = style.geometry
    return Camera(zone=(geometry.zone_center, geometry.zone_radius))


def film_policies(
    config: Config, paths: RunPaths, histories: dict[str, HistoryRecord]
) -> tuple[dict[str, list[np.ndarray]], Camera]:
    """Per filmed policy, the frames of each of its first ``[report] videos`` evaluation episodes, and the
    camera that took them; the episodes are spread over the run's rollout workers."""
    played = shots(config, paths, histories)
    count = config.report.videos
    seeds = episode_seeds(Stream.EVALUATION, config.run.seed, count)
    camera = camera_of(config)
    with rollout_runner(config) as runner:
        films = runner.film(
            [(spec, int(s)) for specs in played.values() for spec, s in zip(specs, seeds, strict=True)],
            camera,
        )
    return {name: films[i * count : (i + 1) * count] for i, name in enumerate(played)}, camera
