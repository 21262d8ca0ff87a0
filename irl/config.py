"""Experiment configuration: one TOML file, a section per stage, every value checked on load."""

import dataclasses
import tomllib
import typing
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from common.errors import UserError
from features import FEATURE_MAPS
from features.maps import MAP_STYLE, READABLE_ENVS
from features.regions import AllOf, GoalRegion
from features.styles import GOAL_HIGH, GOAL_LOW, STYLES, Style, StyleGeometry
from irl.maths.methods import METHODS

SUPPORTED_ENVS = ("PandaReach-v3", "PandaReachDense-v3")
RL_ALGOS = ("td3", "ddpg")
HER_STRATEGIES = ("future", "final", "episode")
NOISE_TYPES = ("gaussian", "ornstein-uhlenbeck", "none")
TRANSFER_REWARDS = ("mean", "largest-lambda", "last")
TRANSFER_ALGOS = ("td3", "ddpg", "sac", "tqc")  # experts.training.ALGORITHMS, each with HER
JOINT_CONTROL_ENVS = ("PandaReachJoints-v3", "PandaReachJointsDense-v3")
EVALUATED_APPRENTICES = ("mixtures", "all")
PEER_METHODS = ("gail", "airl")  # the adversarial learners of experts.adversarial
PEER_GENERATORS = ("ppo", "sac")
PEER_ROUND_STEPS = 2048  # experts.adversarial.ROUND_STEPS: a budget below one round trains nothing


def _spec(default: Any, allowed: str, check: Callable[[Any], bool], doc: str) -> Any:
    """A config field: its default, a description of what is allowed, the check, and its meaning."""
    meta = {"allowed": allowed, "check": check, "doc": doc}
    if isinstance(default, list):
        return field(default_factory=lambda: list(default), metadata=meta)
    return field(default=default, metadata=meta)


def _positive_int(default: int, doc: str) -> Any:
    return _spec(default, "an integer >= 1", lambda v: v >= 1, doc)


def _non_negative(default: float, kind: str, doc: str) -> Any:
    return _spec(default, f"{kind} >= 0", lambda v: v >= 0, doc)


def _open_unit(default: float, doc: str) -> Any:
    return _spec(default, "a number in (0, 1)", lambda v: 0 < v < 1, doc)


def _positive(default: float, doc: str) -> Any:
    return _spec(default, "a number > 0", lambda v: v > 0, doc)


def _choice(default: str, choices: tuple[str, ...], doc: str) -> Any:
    return _spec(default, "one of " + ", ".join(choices), lambda v: v in choices, doc)


@dataclass
class RunConfig:
    """[run]: what every stage shares."""

    seed: int = _spec(0, "an integer >= 0", lambda v: v >= 0, "root seed of every random stream")
    env_id: str = _choice("PandaReach-v3", SUPPORTED_ENVS, "panda-gym task")
    horizon: int = _positive_int(50, "fixed episode length T; success never ends an episode")


@dataclass
class ComputeConfig:
    """[compute]: how the work is spread; changing it never changes a result, so no stage reruns."""

    workers: int = _positive_int(2, "processes that share rollouts (feature expectations, evaluation)")
    method_processes: int = _positive_int(
        1, "IRL methods learned side by side, one process each, after the work they share"
    )


@dataclass
class AgentConfig:
    """Hyperparameters of an SB3 off-policy learner with HER (shared by expert and apprentice)."""

    algo: str = _choice("td3", RL_ALGOS, "SB3 algorithm")
    timesteps: int = _positive_int(5000, "env steps of training")
    learning_rate: float = _positive(1e-3, "Adam learning rate")
    batch_size: int = _positive_int(256, "minibatch size")
    tau: float = _open_unit(0.05, "target-network Polyak coefficient")
    net_arch: list[int] = _spec(
        [64, 64], "a non-empty list of integers >= 1", lambda v: bool(v) and min(v) >= 1, "hidden layers"
    )
    buffer_size: int = _positive_int(100_000, "replay buffer capacity")
    learning_starts: int = _positive_int(200, "env steps collected before the first update")
    her_strategy: str = _choice("future", HER_STRATEGIES, "HER goal-selection strategy")
    her_k: int = _positive_int(4, "relabelled goals per real transition")
    noise: str = _choice("gaussian", NOISE_TYPES, "exploration noise process")
    noise_sigma: float = _spec(0.1, "a number >= 0", lambda v: v >= 0, "exploration noise scale")


@dataclass
class ExpertConfig(AgentConfig):
    """[expert]: the demonstrator. ``algo = "scripted"`` is a proportional controller, no training."""

    algo: str = _choice("td3", (*RL_ALGOS, "scripted"), "SB3 algorithm, or the scripted controller")
    timesteps: int = _positive_int(5000, "env steps of training")
    gamma: float = _open_unit(0.95, "the expert's own discount for its true-reward training")
    eval_episodes: int = _positive_int(200, "deterministic evaluation episodes")
    check_every: int = _non_negative(
        1000,
        "an integer",
        "every this many env steps, score the expert deterministically on check_episodes episodes of its "
        "own seeds and stop once its success reaches check_success (timesteps stays the cap); 0 = never",
    )
    check_episodes: int = _positive_int(30, "episodes of each periodic check")
    check_success: float = _spec(
        1.0, "a number in (0, 1]", lambda v: 0 < v <= 1, "success at a periodic check that ends training"
    )
    scripted_gain: float = _positive(1.0, "gain of the scripted controller, in actions per 5 cm")
    style: str = _choice(
        "none",
        STYLES,
        "a preference the task reward does not name; the expert optimises task reward - [style] cost x "
        "the style feature, and goals it could not keep the style for are resampled (see [style])",
    )


@dataclass
class StyleConfig:
    """[style]: the geometry of the styles (metres); used only when [expert] style is not "none"."""

    cost: float = _positive(
        4.0, "cost per step where the style feature is 1 (rule broken), in units of the task's -1 per step"
    )
    above_margin: float = _positive(0.05, "above: height over the goal kept while far from it")
    above_radius: float = _positive(0.03, "above: horizontal distance to the goal below which it may descend")
    above_goal_z_max: float = _positive(0.14, "above: goals higher than this are resampled")
    zone_center: list[float] = _spec(
        [0.0, 0.0, 0.15],
        "3 numbers",
        lambda v: len(v) == 3,
        "avoid: centre of the keep-out sphere",
    )
    zone_radius: float = _positive(0.05, "avoid: radius of the keep-out sphere")
    zone_goal_clearance: float = _non_negative(
        0.04, "a number", "avoid: goals closer than this to the sphere's surface are resampled"
    )

    def geometry(self) -> StyleGeometry:
        return StyleGeometry(**{**dataclasses.asdict(self), "zone_center": tuple(self.zone_center)})


@dataclass
class DemosConfig:
    """[demos]: the demonstrations m."""

    episodes: int = _positive_int(100, "expert episodes stored as demonstrations")
    goal_region: str = _spec(
        "none",
        "'none' or like 'y >= 0' (x, y or z, >= or <=, metres)",
        lambda v: _parses_as_region(v),  # defined below the class
        "the demonstrations' (and the loop's mu estimates') goals: a goal shift; every policy is still "
        "scored on the whole workspace, goals inside (seen) and outside (unseen) the region apart",
    )
    source: str = _spec(
        "expert",
        "'expert', a local Minari dataset id or a path ending in .npz",
        lambda v: bool(v) and not any(c.isspace() for c in v),
        "where the demonstrations come from: 'expert' (the expert stage's rollouts), a local Minari "
        "dataset id (`irl demos --export-minari` writes one) or a .npz of demos.npz's schema; imported, "
        "the first `episodes` of it are the demonstrations and no expert is made",
    )
    short_episodes: str = _choice(
        "refuse",
        ("refuse", "hold"),  # experts.minari_io.SHORT_RULES (this module loads nothing of experts)
        "an imported episode shorter than [run] horizon: refuse the dataset, or hold its last state to "
        "the horizon (zero actions, the reward of that state)",
    )

    @property
    def imported(self) -> bool:
        """Whether the demonstrations come from a dataset instead of the expert stage."""
        return self.source != "expert"

    @property
    def source_is_file(self) -> bool:
        """An imported .npz of demos.npz's schema (else, when imported, a Minari dataset id)."""
        return self.source.endswith(".npz")


def _parses_as_region(text: str) -> bool:
    try:
        GoalRegion.parse(text)
    except ValueError:
        return False
    return True


@dataclass
class FeaturesConfig:
    """[features]: phi and the one discount used for every mu and for the apprentice's objective."""

    map: str = _choice("reach_rbf", tuple(FEATURE_MAPS), "feature map phi")
    gamma: float = _open_unit(0.95, "discount of feature expectations and apprentice training")


@dataclass
class IrlConfig:
    """[irl]: the apprenticeship-learning loop."""

    methods: list[str] = _spec(
        list(METHODS),
        "a list of " + ", ".join(METHODS) + ", each once",
        lambda v: all(m in METHODS for m in v) and len(set(v)) == len(v),
        "IRL methods the pipeline runs (empty: the baselines alone, e.g. more seeds of BC for a curve)",
    )
    epsilon: float = _positive(0.02, "stop when the margin t <= epsilon")
    noise_floor_factor: float = _non_negative(
        1.0,
        "a number",
        "stop also when t <= this x ||stderr(mu_E)|| / sqrt(k), mu_E's noise along one direction (it grows "
        "as demonstrations get fewer); 0: at epsilon only",
    )
    max_iterations: int = _positive_int(4, "at most this many apprentices per method")
    mu_episodes: int = _positive_int(100, "rollouts per apprentice to estimate its mu")


@dataclass
class ApprenticeConfig(AgentConfig):
    """[apprentice]: the RL step inside the loop; its discount is [features].gamma."""

    timesteps: int = _positive_int(2500, "env steps of an apprentice trained from scratch")
    learning_rate: float = _positive(3e-3, "Adam learning rate")
    learning_starts: int = _positive_int(100, "env steps collected before the first update")
    warm_start: bool = _spec(
        True,
        "true or false",
        lambda v: True,
        "start apprentice i >= 2 from the earlier apprentice scoring best under w^(i), with a fresh buffer",
    )
    warm_start_timesteps: int = _positive_int(1000, "env steps of a warm-started apprentice")
    stop_gap: float = _non_negative(
        0.1,
        "a number",
        "end an apprentice's training early once w.(mu_E - mu) of its last stop_episodes training episodes "
        "is at most this (unit w); 0 always trains the full budget",
    )
    stop_episodes: int = _positive_int(5, "training episodes behind each early-stop check")
    reuse_episodes: int = _non_negative(
        20,
        "an integer",
        "episodes of iteration 0's random rollouts, rewards recomputed under w, that start the replay "
        "buffer of an apprentice trained from scratch (at most irl.mu_episodes); 0 = none",
    )


@dataclass
class BCConfig:
    """[bc]: the behaviour-cloning baseline, an MLP from (observation, desired goal) to action."""

    net_arch: list[int] = _spec(
        [64, 64], "a non-empty list of integers >= 1", lambda v: bool(v) and min(v) >= 1, "hidden layers"
    )
    learning_rate: float = _positive(1e-3, "Adam learning rate")
    batch_size: int = _positive_int(256, "minibatch size")
    epochs: int = _positive_int(300, "at most this many passes over the training split")
    patience: int = _positive_int(20, "stop after this many epochs without a better validation loss")
    validation_fraction: float = _open_unit(0.2, "share of demonstration episodes held out")
    seed: int = _spec(0, "an integer >= 0", lambda v: v >= 0, "seed of the split and the initial weights")


@dataclass
class TransferConfig:
    """[transfer]: each method's recovered reward trains a fresh agent (TD3 + HER unless ``algo`` says
    otherwise) in each of these envs, beside a yardstick on the true reward."""

    envs: list[str] = _spec(
        ["PandaReach-v3", "PandaReachJoints-v3"],
        "a non-empty list of env ids",
        lambda v: bool(v) and len(set(v)) == len(v),
        "envs a fresh agent is trained in on each method's reward (the [apprentice] learner)",
    )
    reward: str = _choice(
        "mean",
        TRANSFER_REWARDS,
        "each method's w: the mean of its apprentices' unit w's, that of the apprentice with the largest "
        "mixture weight, or the last apprentice's",
    )
    timesteps: int = _positive_int(7500, "env steps of each fresh agent, from scratch")
    learning_rate: float = _positive(
        1e-3, "Adam learning rate of the fresh agents (the rest of the learner is [apprentice]'s)"
    )
    seed: int = _spec(0, "an integer >= 0", lambda v: v >= 0, "root of the fresh agents' own seeds")
    algo: str = _choice(
        "td3",
        TRANSFER_ALGOS,
        "learner of the fresh agents and their yardstick, with HER and the rest of [apprentice]'s settings "
        "(sac, tqc: no action noise; their entropy explores)",
    )
    joint_angles: bool = _spec(
        False,
        "true or false",
        lambda v: isinstance(v, bool),
        "in joint control (PandaReachJoints-v3) the observation also holds the arm's 7 joint angles",
    )
    start_box: list[list[float]] = _spec(
        [],
        "[] or [[x, y, z], [x, y, z]], a low corner below a high one, metres",
        lambda v: v == [] or (len(v) == 2 and all(len(c) == 3 for c in v) and all(map(_le, *v))),
        "[]: panda-gym's one start pose; else every episode of the fresh agents starts with the end-effector "
        "at a point of this box drawn from its reset seed (where the style can be kept), goals unchanged",
    )
    fine_tune: bool = _spec(
        False,
        "true or false",
        lambda v: isinstance(v, bool),
        "also, in each env, train a task-only agent on the task reward and fine-tune it on each reward for "
        "timesteps more (the same learner)",
    )
    fresh: bool = _spec(
        True,
        "true or false",
        lambda v: isinstance(v, bool),
        "train a fresh agent from scratch on each reward in each env; false: the fine-tunes alone (with "
        "fine_tune)",
    )
    fine_tune_from: str = _spec(
        "",
        "'' or the path of a saved model (.zip)",
        lambda v: isinstance(v, str),
        "with fine_tune: fine-tune this agent (SB3, of [transfer] algo and [apprentice] net_arch, made for "
        "the one env of [transfer] envs) instead of training the task-only agent; '': train it",
    )
    recovered: bool = _spec(
        True,
        "true or false",
        lambda v: isinstance(v, bool),
        "train agents on each method's recovered reward (false: the yardstick alone, to choose a learner)",
    )


def _le(low: float, high: float) -> bool:
    return low <= high


def _budgets(v: Any) -> bool:
    ints = bool(v) and all(isinstance(b, int) and not isinstance(b, bool) for b in v)
    return ints and v[0] >= PEER_ROUND_STEPS and all(a < b for a, b in zip(v, v[1:], strict=False))


@dataclass
class PeersConfig:
    """[peers]: GAIL and AIRL from imitation on the run's demonstrations (`irl peers`, an optional extra)."""

    methods: list[str] = _spec(
        list(PEER_METHODS),
        "a list of " + ", ".join(PEER_METHODS),
        lambda v: all(m in PEER_METHODS for m in v) and len(set(v)) == len(v),
        "adversarial imitation methods `irl peers` trains (empty: the yardstick only)",
    )
    yardstick: bool = _spec(
        True,
        "true or false",
        lambda v: isinstance(v, bool),
        "also train the generator's learner on the true reward, the same budgets (needs no imitation)",
    )
    budgets: list[int] = _spec(
        [20480, 81920],
        f"increasing integers, the first >= {PEER_ROUND_STEPS} (one round of the generator)",
        _budgets,
        "generator env steps at which each method's policy is kept and scored; the last: all its training",
    )
    generator: str = _choice(
        "ppo", PEER_GENERATORS, "the generator's RL algorithm: PPO as in imitation's benchmark, or SAC"
    )
    seed: int = _spec(0, "an integer >= 0", lambda v: v >= 0, "root of the adversarial learners' own seeds")


@dataclass
class EvaluateConfig:
    """[evaluate]: scoring on the true task."""

    episodes: int = _positive_int(200, "deterministic episodes per policy")
    apprentices: str = _choice(
        "mixtures",
        EVALUATED_APPRENTICES,
        "which apprentices play the evaluation episodes: those that play in their method's mixture (the "
        "others are scored on the episodes of their mu estimate; under a [demos] goal_region all play), "
        "or all",
    )


@dataclass
class ReportConfig:
    """[report]: figures and clips."""

    path_episodes: int = _positive_int(4, "episodes drawn in the end-effector path figure")
    videos: int = _spec(
        2,
        "an integer >= 0",
        lambda v: v >= 0,
        "evaluation episodes filmed per policy (expert, BC, task-only, each mixture) as an animated "
        "image in the report; 0: no clips",
    )


@dataclass
class Config:
    run: RunConfig = field(default_factory=RunConfig)
    compute: ComputeConfig = field(default_factory=ComputeConfig)
    expert: ExpertConfig = field(default_factory=ExpertConfig)
    style: StyleConfig = field(default_factory=StyleConfig)
    demos: DemosConfig = field(default_factory=DemosConfig)
    features: FeaturesConfig = field(default_factory=FeaturesConfig)
    irl: IrlConfig = field(default_factory=IrlConfig)
    apprentice: ApprenticeConfig = field(default_factory=ApprenticeConfig)
    bc: BCConfig = field(default_factory=BCConfig)
    transfer: TransferConfig = field(default_factory=TransferConfig)
    peers: PeersConfig = field(default_factory=PeersConfig)
    evaluate: EvaluateConfig = field(default_factory=EvaluateConfig)
    report: ReportConfig = field(default_factory=ReportConfig)

    @property
    def run_style(self) -> Style:
        """The expert's style with the run's geometry ("none" keeps every goal)."""
        return Style(self.expert.style, self.style.geometry())

    @property
    def demo_region(self) -> GoalRegion | None:
        """[demos] goal_region (None: the whole workspace)."""
        return GoalRegion.parse(self.demos.goal_region)

    def goal_filter(self) -> Any:
        """The goals every env of the run may draw: those its style can be kept for (None: all)."""
        style = self.run_style
        return style.goal_ok if style.active else None

    def demo_goal_filter(self) -> Any:
        """What the demonstrations' goals must pass: the style's filter and the region (None: anything)."""
        run_filter, region = self.goal_filter(), self.demo_region
        if region is None:
            return run_filter
        return region if run_filter is None else AllOf((run_filter, region))

    def to_dict(self) -> dict[str, dict[str, Any]]:
        return dataclasses.asdict(self)

    def to_toml(self) -> str:
        return tomli_w.dumps(self.to_dict())


def _type_ok(value: Any, annotation: Any) -> bool:
    if annotation is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if annotation is int:
        return isinstance(value, int) and not isinstance(value, bool)
    origin = typing.get_origin(annotation)
    if origin is list:
        (item,) = typing.get_args(annotation)
        return isinstance(value, list) and all(_type_ok(v, item) for v in value)
    return isinstance(value, annotation)


def _type_name(annotation: Any) -> str:
    return (
        getattr(annotation, "__name__", str(annotation))
        if typing.get_origin(annotation) is None
        else str(annotation)
    )


def _build_section(name: str, cls: type, raw: Any, source: str) -> Any:
    if not isinstance(raw, dict):
        raise UserError(f"{source}: [{name}] must be a table of keys, got {raw!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    values = {}
    for key, value in raw.items():
        if key not in fields:
            raise UserError(
                f"{source}: unknown key {name}.{key}; allowed keys of [{name}]: {', '.join(fields)}"
            )
        meta = fields[key].metadata
        if not _type_ok(value, hints[key]):
            raise UserError(
                f"{source}: {name}.{key} = {value!r} has the wrong type; expected {meta['allowed']}"
            )
        if hints[key] is float:
            value = float(value)
        if not meta["check"](value):
            raise UserError(f"{source}: {name}.{key} = {value!r} is invalid; expected {meta['allowed']}")
        values[key] = value
    return cls(**values)


def config_from_dict(raw: dict[str, Any], source: str) -> Config:
    """Validate a parsed TOML document; every problem raises :class:`UserError` naming key and value."""
    sections = {f.name: f for f in dataclasses.fields(Config)}
    built = {}
    for name, value in raw.items():
        if name not in sections:
            raise UserError(f"{source}: unknown section [{name}]; allowed sections: {', '.join(sections)}")
        built[name] = _build_section(name, typing.get_type_hints(Config)[name], value, source)
    config = Config(**built)
    _check_style(config, source)
    _check_goals(config, source)
    _check_fine_tune(config, source)
    if not config.peers.methods and not config.peers.yardstick:
        raise UserError(
            f"{source}: peers.methods is empty and peers.yardstick false: `irl peers` has nothing to train"
        )
    return config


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


def load_config(path: Path, overrides: list[str] = ()) -> Config:  # type: ignore[assignment]
    """Read, override (``section.key=value``, the value in TOML syntax or a bare word) and validate."""
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"config file {path} does not exist; pass an existing --config file") from None
    except IsADirectoryError:
        raise UserError(f"config path {path} is a directory; pass a TOML file to --config") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise UserError(f"config file {path} is not valid TOML: {exc}") from None
    for override in overrides:
        apply_override(raw, override)
    return config_from_dict(raw, str(path))


def apply_override(raw: dict[str, Any], override: str) -> None:
    """Set ``section.key=value`` in a parsed document, parsing value as TOML (or a bare string)."""
    target, sep, text = override.partition("=")
    section, dot, key = target.strip().partition(".")
    if not sep or not dot or not section or not key:
        raise UserError(f"override {override!r} must look like section.key=value, e.g. expert.algo=ddpg")
    raw.setdefault(section, {})[key.strip()] = parse_value(text)


def parse_value(text: str) -> Any:
    """An override's value as TOML reads it (a number stays a number), or the bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text.strip()


def section_toml(config: Config, *names: str) -> str:
    """The TOML text of the named sections (or single keys, ``section.key``): a stage's parameter file."""
    full = config.to_dict()
    chosen: dict[str, dict[str, Any]] = {}
    for name in names:
        section, _, key = name.partition(".")
        values = full[section] if not key else {key: full[section][key]}
        chosen.setdefault(section, {}).update(values)
    return tomli_w.dumps(chosen)


def describe_keys() -> str:
    """Every section and key with its default, allowed values and meaning (for the README and --help)."""
    lines = []
    for section in dataclasses.fields(Config):
        cls = typing.get_type_hints(Config)[section.name]
        lines.append(cls.__doc__.splitlines()[0])
        for f in dataclasses.fields(cls):
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc,operator]
            value = tomli_w.dumps({"v": default})[4:].strip()
            lines.append(f"  {f.name} = {value}: {f.metadata['doc']} ({f.metadata['allowed']})")
    return "\n".join(lines)
