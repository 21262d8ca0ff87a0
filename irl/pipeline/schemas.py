"""The typed records of a run's JSON files: each is written and read through one frozen dataclass
(see :mod:`common.records`), with its schema version."""

from dataclasses import dataclass, field
from typing import Any

from common.records import from_json_data
from irl.maths.shortfall import Shortfall


@dataclass(frozen=True)
class IterationRecord:
    """One policy of the loop in ``history.json``: pi^(0) is the random policy (no w, no t)."""

    index: int
    w: list[float] | None
    t: float | None
    mu: list[float]
    mu_stderr: list[float]
    metrics: dict[str, Any]
    distance_to_expert: float
    reward_vs_true: dict[str, float] | None = None  # style runs: cosine and EPIC against w*
    #: apprentices: (w/||w||) . (mu_E - mu) and its standard error (:mod:`irl.maths.shortfall`)
    shortfall: float | None = None
    shortfall_stderr: float | None = None

    def beyond(self, tolerance: float) -> bool:
        """Whether its shortfall exceeds what noise and ``tolerance`` explain (False where none is
        recorded): with the early-stop gap, the RL step fell short of its w."""
        if self.shortfall is None or self.shortfall_stderr is None:
            return False
        return Shortfall(self.shortfall, self.shortfall_stderr).exceeds(tolerance)


@dataclass(frozen=True)
class MixtureRecord:
    """The loop's output: a mixture of its apprentices, one drawn per episode with probability lam."""

    over: str
    indices: list[int]
    lam: list[float] = field(metadata={"json": "lambda"})
    mu: list[float]
    distance_to_expert: float
    relative_distance: float


@dataclass(frozen=True)
class HistoryRecord:
    """``irl/<method>/history.json``: every iteration, the final margin, why it stopped, the mixture."""

    SCHEMA = 2  # 2: stop_threshold

    method: str
    feature_map: str
    components: list[str]
    gamma: float
    horizon: int
    epsilon: float
    stop_threshold: float  # max(epsilon, the noise of mu_E along a direction): see learn.stop_threshold
    mu_expert: list[float]
    mu_expert_stderr: list[float]
    noise_floor: float
    iterations: tuple[IterationRecord, ...]
    final_t: float
    final_t_over: str
    final_w: list[float]
    stop_reason: str
    final_t_below_noise_floor: bool
    mixture: MixtureRecord
    apprentice_env_steps: int
    wall_s: float
    #: the shortfall an apprentice may have beyond noise: [apprentice] stop_gap, where training may end
    shortfall_tolerance: float = 0.0

    @property
    def apprentices(self) -> tuple[IterationRecord, ...]:
        """pi^(1..n), without the random policy."""
        return self.iterations[1:]

    @property
    def short_of_their_w(self) -> list[int]:
        """The apprentices whose shortfall noise and the early-stop gap do not explain."""
        return [it.index for it in self.apprentices if it.beyond(self.shortfall_tolerance)]

    @property
    def largest_shortfall(self) -> float | None:
        found = [it.shortfall for it in self.apprentices if it.shortfall is not None]
        return max(found) if found else None


@dataclass(frozen=True)
class StyleScores:
    """How often a policy broke its run's style (:func:`irl.maths.style.summarise_style`)."""

    OMIT_DEFAULTS = True

    style: str
    violation_rate: float  # the share of episodes that ever broke it
    violation_ci95: list[float]
    mean_violating_steps: float
    min_clearance: float | None = None  # avoid: the smallest distance to the zone's surface (< 0: inside)
    mean_min_clearance: float | None = None
    #: the style's one number: the share of episodes that reached the goal and never broke the style
    reached_and_kept_rate: float | None = None
    reached_and_kept_ci95: list[float] | None = None


@dataclass(frozen=True)
class Scores:
    """One policy's, transferred agent's or peer's scores on the evaluation seeds, as the evaluate,
    transfer and peers stages write them. Only the parts a row has are written (``OMIT_DEFAULTS``)."""

    OMIT_DEFAULTS = True

    # The true task (:func:`irl.maths.stats.summarise_true_task`), the style in a style run, and under a
    # [demos] goal_region the same again for the goals inside it ("seen") and outside ("unseen").
    success_rate: float
    success_ci95: list[float]
    mean_return: float
    return_ci95: list[float]
    episodes: int
    style: StyleScores | None = None
    goals: dict[str, "Scores"] = field(default_factory=dict)
    # What was scored: the kind of policy (expert, bc, apprentice, mixture, closest, peer, ...), the
    # method it belongs to, the loop's iteration and margin, a mixture's components and weights, and
    # where its episodes came from ("mu": those of its mu estimate; "demonstrations": imported).
    kind: str = ""
    method: str = ""
    iteration: int | None = None
    t: float | None = None
    indices: list[int] | None = None
    lam: list[float] | None = None
    scored_on: str = ""
    # Its feature expectations, normalised scores, and what it cost to train.
    mu: list[float] | None = None
    mu_distance: float | None = None
    normalised_success_rate: float | None = None
    normalised_mean_return: float | None = None
    train_env_steps: int | None = None
    train_epochs: int | None = None  # BC: a regression, no env step
    train_wall_s: float | None = None
    # A transferred agent: the content key it was trained from, its start (from scratch or fine-tuned),
    # env, seed and reward weights, which apprentices' w it took, the file given to fine-tune, and the
    # learner's record (:func:`experts.training.train`).
    key: str = ""
    start: str = ""
    env_id: str = ""
    seed: int | None = None
    w: list[float] | None = None
    from_apprentices: list[int] | None = None
    given: str = ""
    algo: str = ""
    learner: str = ""  # e.g. "sbx td3 + HER, every step" ("": trained before learners were named)
    timesteps: int | None = None
    budget_timesteps: int | None = None
    stopped_early: bool | None = None
    reused_transitions: int | None = None
    checks: list[Any] | None = None
    wall_s: float | None = None
    # A peer: the generator env steps at which it was kept.
    budget: int | None = None

    @property
    def violation_rate(self) -> float | None:
        """The style's violation rate (None outside a style run)."""
        return None if self.style is None else self.style.violation_rate

    @property
    def reached_and_kept_rate(self) -> float | None:
        """The share of episodes that reached the goal and never broke the style (None outside a style
        run, or where it was not recorded)."""
        return None if self.style is None else self.style.reached_and_kept_rate


def scores_from(data: dict[str, Any], where: str) -> Scores:
    """A :class:`Scores` from its JSON (a row of an artifact, or a finished agent's metrics)."""
    return from_json_data(Scores, data, where)


@dataclass(frozen=True)
class EvaluationRecord:
    """``evaluation.json``: every policy of the run scored on the evaluation seeds."""

    SCHEMA = 1

    episodes: int
    seed: int
    mu_expert_demos: list[float]
    components: list[str]
    style: str
    policies: dict[str, Scores]
    wall_s: float

    @property
    def style_run(self) -> bool:
        return self.style != "none"


@dataclass(frozen=True)
class TransferResults:
    """``transfer/results.json``: every fresh agent trained on a recovered (or the true) reward."""

    SCHEMA = 1

    envs: list[str]
    timesteps: int
    reward: str
    agents: tuple[Scores, ...]
    algo: str = "td3"  # [transfer] algo (records written before it existed were TD3's)
    learner: str = ""  # the learner of every agent (e.g. "sbx td3 + HER, every step"); "": not recorded
    joint_angles: bool = False
    start_box: list[list[float]] = field(default_factory=list)
    fine_tune: bool = False
    fine_tune_from: str = ""  # [transfer] fine_tune_from: the user's agent fine-tuned ('': the task-only one)
    #: under a start_box: per env the run's own policies (expert, BC, mixtures, ...) scored there unchanged
    as_they_are: dict[str, dict[str, Scores]] = field(default_factory=dict)


@dataclass(frozen=True)
class PeerResults:
    """``peers/results.json``: GAIL and AIRL (imitation's at each budget, the same-learner ones at their
    [peers] her_timesteps), scored like every policy."""

    SCHEMA = 1

    budgets: list[int]
    demo_episodes: int
    generator: str  # the generators' RL algorithm ([peers] generator)
    #: one entry per method (the yardsticks: ``true-reward``, ``true-reward-her``) and budget: its
    #: scores, ``method``, ``budget``, ``train_env_steps``, ``train_wall_s``, ``learner``
    agents: tuple[Scores, ...]


@dataclass(frozen=True)
class ExpertMetrics:
    """``expert/metrics.json``: how the expert was made and how it scores on the evaluation seeds."""

    SCHEMA = 1

    algo: str
    timesteps: int  # env steps of training (0: scripted)
    training: dict[str, Any]  # the learner's metrics: budget, periodic checks, wall time
    wall_s: float
    success_rate: float
    success_ci95: list[float]
    mean_return: float
    return_ci95: list[float]
    eval_episodes: int
    seed: int
    env_id: str
    horizon: int
    style: dict[str, Any] | None = None  # the style's violation rate and interval (style runs)
    w_star: list[float] | None = None
    c_star: float | None = None
