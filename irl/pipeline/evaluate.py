"""The evaluate stage: every policy of the run scored on the true task, on seeds no stage trained on."""

import dataclasses
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from common.errors import UserError
from common.files import read_json, write_npz
from common.records import write_record
from experts.demos import load_demos
from experts.episodes import Episodes, load_episodes
from experts.policies import Cloned, NearestDemo, Random, Saved, behaviour_digest
from experts.rollouts import RolloutRunner
from experts.seeding import Stream, episode_seeds, stream_rng
from features import estimate_feature_expectations
from irl.config import Config
from irl.maths.stats import normalised, summarise_true_task
from irl.maths.style import summarise_style
from irl.pipeline.freshness import Log
from irl.pipeline.history import load_history
from irl.pipeline.job import StageJob
from irl.pipeline.records import expert_policy, load_expert_features, load_expert_metrics
from irl.pipeline.rundir import RunPaths
from irl.pipeline.schemas import EvaluationRecord, HistoryRecord, Scores, StyleScores
from irl.pipeline.wiring import feature_map_of, features_of, rollout_runner


def mixture_draw(lam: np.ndarray, episodes: int, rng: Any) -> np.ndarray:
    """Which component plays each of the mixture's ``episodes`` episodes: drawn with probability lam (the
    draws of :func:`irl.bench.mixture_episodes`, which plays them)."""
    return rng.choice(len(lam), size=episodes, p=lam)


def mixture_choice(config: Config, method: str, lam: np.ndarray) -> np.ndarray:
    """The run's draw for ``method``'s mixture: which of its apprentices (index into the mixture) plays
    each evaluation episode. The report films the same episodes."""
    rng = stream_rng(Stream.EVALUATION, config.run.seed, salt=1 + list(config.irl.methods).index(method))
    return mixture_draw(lam, config.evaluate.episodes, rng)


def mixture_of(components: Sequence[Episodes | None], choice: np.ndarray) -> Episodes:
    """The mixture's episodes from its components' own episodes on the same seeds, with no new rollout.

    A deterministic policy plays the same episode on the same seed, so episode e, played by component
    ``choice[e]``, is that component's own; a component ``choice`` never names is not read (it may be None).
    """
    arrays: dict[str, np.ndarray] = {}
    for j in np.unique(choice):
        component = components[int(j)]
        if component is None:
            raise ValueError(f"component {j} plays episodes of the mixture and has none")
        rows = choice == j
        for name, array in component.arrays().items():
            arrays.setdefault(name, np.empty_like(array))[rows] = array[rows]
    return Episodes(**arrays)


def true_task_scores(config: Config, episodes: Episodes, split: bool = True) -> Scores:
    """Success and return with their intervals; in a style run the style metrics; under a [demos]
    goal_region (and ``split``) the same again under ``goals`` for the goals inside it ("seen" in the
    demonstrations) and outside ("unseen"), a side with no evaluated goal left out."""
    style, region = config.run_style, config.demo_region
    goals = {}
    if split and region is not None:
        inside = region.contains(episodes.desired_goal[:, 0])
        goals = {
            part: true_task_scores(config, episodes.take(np.flatnonzero(mask)), split=False)
            for part, mask in (("seen", inside), ("unseen", ~inside))
            if mask.any()
        }
    return Scores(
        **summarise_true_task(episodes.final_success, episodes.returns),
        style=(
            StyleScores(
                **summarise_style(
                    style, episodes.achieved_goal, episodes.desired_goal, episodes.final_success
                )
            )
            if style.active
            else None
        ),
        goals=goals,
    )


def policy_scores(config: Config, episodes: Episodes, mu_expert: np.ndarray, **about: Any) -> Scores:
    """:func:`true_task_scores` with the episodes' mu and its distance to mu_E, and ``about`` (what was
    scored: :class:`~irl.pipeline.schemas.Scores` fields)."""
    estimate = estimate_feature_expectations(
        features_of(episodes, feature_map_of(config)), config.features.gamma
    )
    return dataclasses.replace(
        true_task_scores(config, episodes),
        mu=estimate.mu.tolist(),
        mu_distance=float(np.linalg.norm(estimate.mu - mu_expert)),
        **about,
    )


class Scoreboard:
    """True-task scores, style metrics (in a style run) and end-effector paths of every policy, by name.

    ``rollouts`` plays a saved model at most once: two apprentices with equal networks (both methods train
    the same first one) share their episodes.
    """

    def __init__(self, config: Config, mu_expert: np.ndarray, log: Log) -> None:
        self.config, self.mu_expert, self.log = config, mu_expert, log
        self.style = config.run_style
        self.scores: dict[str, Scores] = {}
        self.paths: dict[str, np.ndarray] = {}
        self._played: dict[str, Episodes] = {}

    def rollouts(self, runner: RolloutRunner, policy: Saved, seeds: np.ndarray) -> Episodes:
        """The evaluation episodes of a saved model, rolled out only for a model not seen before."""
        digest = behaviour_digest(policy.path)
        if digest is None:  # unreadable: let the rollout raise its one-line error
            return runner.run(policy, seeds)
        if digest not in self._played:
            self._played[digest] = runner.run(policy, seeds)
        return self._played[digest]

    def add(self, name: str, kind: str, episodes: Episodes, train_steps: int, **about: Any) -> None:
        """Score ``episodes`` as policy ``name`` of ``kind``; ``about``: further fields of its row."""
        entry = policy_scores(
            self.config, episodes, self.mu_expert, kind=kind, train_env_steps=int(train_steps), **about
        )
        kept = ""
        if entry.style is not None:
            kept = f", {self.style.name} violated in {entry.style.violation_rate:.1%}"
        if entry.scored_on == "mu":
            kept += f" (on its {len(episodes)} mu episodes)"
        for part, scores in entry.goals.items():
            kept += f", {part} goals {scores.success_rate:.3f}"
        self.scores[name] = entry
        # Every episode's path is kept; the report chooses how many to draw ([report] path_episodes).
        self.paths[f"{name}/achieved_goal"] = episodes.achieved_goal.astype(np.float32)
        self.paths[f"{name}/desired_goal"] = episodes.desired_goal[:, 0].astype(np.float32)
        self.log(f"evaluate: {name}: success {entry.success_rate:.3f}, return {entry.mean_return:.2f}{kept}")

    def add_normalised_scores(self) -> None:
        expert, random = self.scores["expert"], self.scores["random"]
        self.scores = {
            name: dataclasses.replace(
                entry,
                normalised_success_rate=normalised(
                    entry.success_rate, random.success_rate, expert.success_rate
                ),
                normalised_mean_return=normalised(entry.mean_return, random.mean_return, expert.mean_return),
            )
            for name, entry in self.scores.items()
        }


def rolls_out_every_apprentice(config: Config) -> bool:
    """Whether every apprentice gets the evaluation episodes, not only those in a mixture.

    Under a [demos] goal_region the loop's mu episodes drew only the demonstrated goals, so they cannot
    stand in for the evaluation's goals.
    """
    return config.evaluate.apprentices == "all" or config.demo_region is not None


def _lineage_steps(history: HistoryRecord) -> dict[int, int]:
    """Each apprentice's env steps, a warm-started one's with those of the apprentice it started from."""
    lineage: dict[int, int] = {}
    for it in history.apprentices:
        lineage[it.index] = it.metrics.get("timesteps", 0) + lineage.get(
            it.metrics.get("warm_start_from", -1), 0
        )
    return lineage


def _score_apprentices(
    board: Scoreboard,
    runner: RolloutRunner,
    config: Config,
    paths: RunPaths,
    history: HistoryRecord,
    seeds: np.ndarray,
    rolled_out: set[int],
    outputs_only: bool,
) -> dict[int, Episodes]:
    """Every apprentice of ``history`` (with ``outputs_only``, those in ``rolled_out`` alone) on the
    evaluation seeds where it is ``rolled_out`` (or every one is), else on its mu episodes; the episodes
    each played, by iteration."""
    method, lineage, played = history.method, _lineage_steps(history), {}
    for it in history.apprentices:
        if outputs_only and it.index not in rolled_out:
            continue
        if it.index in rolled_out or rolls_out_every_apprentice(config):
            played[it.index] = board.rollouts(runner, Saved(paths.apprentice_model(method, it.index)), seeds)
            scored_on = "evaluation"
        else:
            played[it.index] = load_episodes(paths.mu_episodes(method, it.index), "rerun `irl learn --force`")
            scored_on = "mu"
        board.add(
            f"{method}/apprentice_{it.index}",
            "apprentice",
            played[it.index],
            lineage[it.index],
            method=method,
            iteration=it.index,
            t=it.t,
            scored_on=scored_on,
        )
    return played


def _score_method(
    board: Scoreboard,
    runner: RolloutRunner,
    config: Config,
    paths: RunPaths,
    method: str,
    seeds: np.ndarray,
    outputs_only: bool = False,
) -> None:
    """Every apprentice of ``method``, its mixture and its apprentice closest to mu_E.

    An apprentice that plays some of the mixture's episodes, or is the closest, plays the evaluation
    seeds (the mixture's episodes are its own); the others, whose scores only the per-iteration figures
    and the table's dagger rows show, are scored on the episodes their mu was estimated from
    (``scored_on: "mu"``), unless :func:`rolls_out_every_apprentice`. With ``outputs_only`` (another env
    than the loop's, whose mu episodes say nothing there) only the mixture and the closest are scored.
    """
    history = load_history(paths.history(method), method)
    mixture = history.mixture
    if not set(mixture.indices) <= {it.index for it in history.apprentices}:
        raise UserError(f"{paths.history(method)}: its mixture names policies without a model; rerun learn")
    lam = np.asarray(mixture.lam)
    choice = mixture_choice(config, method, lam)
    # Abbeel & Ng's other output rule: the one apprentice whose mu (the loop's estimate) is closest to mu_E.
    closest = min(history.apprentices, key=lambda it: it.distance_to_expert, default=None)
    rolled_out = {mixture.indices[j] for j in np.unique(choice)} | ({closest.index} if closest else set())
    played = _score_apprentices(board, runner, config, paths, history, seeds, rolled_out, outputs_only)
    episodes = mixture_of([played.get(i) for i in mixture.indices], choice)
    steps = sum(it.metrics.get("timesteps", 0) for it in history.apprentices)
    board.add(
        f"{method}/mixture",
        "mixture",
        episodes,
        steps,
        method=method,
        lam=lam.tolist(),
        indices=mixture.indices,
    )
    if closest is not None:  # always rolled out, so its apprentice row holds its episodes and cost
        index = closest.index
        steps = board.scores[f"{method}/apprentice_{index}"].train_env_steps or 0
        board.add(f"{method}/closest", "closest", played[index], steps, method=method, iteration=index)


def score_as_they_are(config: Config, paths: RunPaths, runner: RolloutRunner, log: Log) -> dict[str, Scores]:
    """The run's policies, unchanged, in the env of ``runner`` (e.g. with starts the demonstrations never
    had): expert, random, BC, the task-only agent, each method's mixture and closest apprentice, scored as
    ``evaluate`` scores them (same seeds, mu distance to the demonstrations' mu_E)."""
    run = config.run
    seeds = episode_seeds(Stream.EVALUATION, run.seed, config.evaluate.episodes)
    board = Scoreboard(config, np.asarray(load_expert_features(config, paths)["mu"]), log)
    board.add("expert", "expert", runner.run(expert_policy(config, paths), seeds), 0)
    board.add("random", "random", runner.run(Random((run.seed, Stream.EVALUATION)), seeds), 0)
    board.add("bc", "bc", runner.run(Cloned(paths.bc_policy), seeds), 0)
    if config.run_style.active:
        board.add("task-only", "task-only", runner.run(Saved(paths.task_only_model), seeds), 0)
    for method in config.irl.methods:
        _score_method(board, runner, config, paths, method, seeds, outputs_only=True)
    board.add_normalised_scores()
    return board.scores


def _stored_expert_episodes(paths: RunPaths, seeds: np.ndarray) -> Episodes | None:
    """The expert stage's own evaluation episodes where they cover ``seeds`` (the first of them), else None.

    A deterministic expert plays the same episode on the same seed: rolling it out again would repeat them.
    """
    stored = load_episodes(paths.expert_episodes, "rerun `irl expert --force`")
    if len(stored) < len(seeds) or not np.array_equal(stored.seeds[: len(seeds)], seeds):
        return None
    return stored.take(slice(0, len(seeds)))


def run_evaluate(job: StageJob) -> None:
    """Score expert, random, BC, the task-only agent, every apprentice, each mixture and closest apprentice
    into ``evaluation.json``; under a [demos] goal_region also the nearest-demonstration replay
    (:class:`experts.policies.NearestDemoReplay`), the measure of how much the shift asks of a copier."""
    config, paths, log = job.config, job.paths, job.log
    methods = list(config.irl.methods)
    start = time.perf_counter()
    run = config.run
    mu_expert = np.asarray(load_expert_features(config, paths)["mu"])
    feature_map = feature_map_of(config)
    expert_metrics = load_expert_metrics(paths)
    bc = read_json(paths.bc_metrics, "behaviour-cloning metrics", "bc")
    seeds = episode_seeds(Stream.EVALUATION, run.seed, config.evaluate.episodes)
    board = Scoreboard(config, mu_expert, log)
    with rollout_runner(config) as runner:
        if config.demos.imported:  # no expert to play: its row is the demonstrations' own scores
            demos = load_demos(paths.demos, env_id=run.env_id, horizon=run.horizon)
            board.add("expert", "expert", demos, 0, scored_on="demonstrations")
        else:
            expert_episodes = _stored_expert_episodes(paths, seeds)
            if expert_episodes is None:
                expert_episodes = runner.run(expert_policy(config, paths), seeds)
            board.add("expert", "expert", expert_episodes, expert_metrics.timesteps)
        board.add("random", "random", runner.run(Random((run.seed, Stream.EVALUATION)), seeds), 0)
        cost = {"train_epochs": bc["epochs"], "train_wall_s": bc["wall_s"]}  # no env step: a regression
        board.add("bc", "bc", runner.run(Cloned(paths.bc_policy), seeds), 0, **cost)
        if config.demo_region is not None:  # a goal shift: what copying the nearest motion does off it
            replay = NearestDemo(paths.demos, run.env_id, run.horizon)
            board.add("replay", "replay", runner.run(replay, seeds), 0)
        if config.run_style.active:
            task_only = read_json(paths.task_only_metrics, "task-only metrics", "task-only")
            episodes = runner.run(Saved(paths.task_only_model), seeds)
            board.add("task-only", "task-only", episodes, task_only.get("timesteps", 0))
        for method in methods:
            _score_method(board, runner, config, paths, method, seeds)
    board.add_normalised_scores()
    write_npz(paths.evaluation_paths, board.paths)
    evaluation = EvaluationRecord(
        episodes=config.evaluate.episodes,
        seed=run.seed,
        mu_expert_demos=mu_expert.tolist(),
        components=list(feature_map.component_names),
        style=config.run_style.name,
        policies=board.scores,
        wall_s=round(time.perf_counter() - start, 3),
    )
    write_record(paths.evaluation, evaluation)
    log(f"evaluate: {len(board.scores)} policies -> {paths.evaluation}")
