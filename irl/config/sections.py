"""The thirteen sections of a run's configuration, one dataclass each, and the :class:`Config` of them."""

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import tomli_w

from features import FEATURE_MAPS
from features.regions import AllOf, GoalRegion
from features.styles import STYLES, Style, StyleGeometry
from irl.config.fields import choice, non_negative, open_unit, positive, positive_int, spec
from irl.maths.methods import METHODS

SUPPORTED_ENVS = ("PandaReach-v3", "PandaReachDense-v3")
# experts.learners' registry, each with HER: which algorithms each backend (library) has.
LEARNER_ALGOS = {"sb3": ("td3", "ddpg", "sac", "tqc"), "sbx": ("td3", "sac", "tqc", "crossq")}
RL_ALGOS = ("td3", "ddpg", "sac", "tqc", "crossq")
# experts.learners' too: the learners with an entropy target.
ENTROPY_ALGORITHMS = ("sac", "tqc", "crossq")
HER_STRATEGIES = ("future", "final", "episode")
NOISE_TYPES = ("gaussian", "ornstein-uhlenbeck", "none")
TRANSFER_REWARDS = ("mean", "largest-lambda", "last")
MIXTURE_RULES = ("nearest", "best-within-noise")
TRANSFER_ALGOS = RL_ALGOS
JOINT_CONTROL_ENVS = ("PandaReachJoints-v3", "PandaReachJointsDense-v3")
EVALUATED_APPRENTICES = ("mixtures", "all")
IMITATION_METHODS = ("gail", "airl")  # imitation's, with their own generator (experts.adversarial)
SAME_LEARNER_METHODS = ("gail-her", "airl-her")  # on the apprentices' learner (experts.adversarial_her)
PEER_METHODS = IMITATION_METHODS + SAME_LEARNER_METHODS
PEER_GENERATORS = ("ppo", "sac")
PEER_ROUND_STEPS = 2048  # experts.adversarial.ROUND_STEPS: a budget below one round trains nothing


@dataclass
class RunConfig:
    """[run]: what every stage shares."""

    seed: int = spec(0, "an integer >= 0", lambda v: v >= 0, "root seed of every random stream")
    env_id: str = choice("PandaReach-v3", SUPPORTED_ENVS, "panda-gym task")
    horizon: int = positive_int(50, "fixed episode length T; success never ends an episode")


@dataclass
class ComputeConfig:
    """[compute]: how the work is spread; changing it never changes a result, so no stage reruns."""

    workers: int = positive_int(2, "processes that share rollouts (feature expectations, evaluation)")
    method_processes: int = positive_int(
        1, "IRL methods learned side by side, one process each, after the work they share"
    )


@dataclass
class AgentConfig:
    """Hyperparameters of an off-policy learner with HER (shared by expert and apprentice)."""

    algo: str = choice(
        "td3", RL_ALGOS, "algorithm (sac, tqc, crossq: no action noise; their entropy explores)"
    )
    backend: str = choice(
        "sb3",
        tuple(LEARNER_ALGOS),
        "library: sb3 (Stable-Baselines3, torch) or sbx (its JAX port; no ddpg, adds crossq)",
    )
    train_freq: int = positive_int(
        1, "env steps between updates, and gradient steps in each (sbx runs them in one batched call)"
    )
    gradient_steps: int = spec(
        -1,
        "-1 or an integer >= 1",
        lambda v: isinstance(v, int) and (v == -1 or v >= 1),
        "gradient steps in each update instead (more than train_freq: more updates per env step); -1: "
        "train_freq's",
    )
    timesteps: int = positive_int(5000, "env steps of training")
    learning_rate: float = positive(1e-3, "Adam learning rate")
    batch_size: int = positive_int(256, "minibatch size")
    tau: float = open_unit(0.05, "target-network Polyak coefficient")
    net_arch: list[int] = spec(
        [64, 64], "a non-empty list of integers >= 1", lambda v: bool(v) and min(v) >= 1, "hidden layers"
    )
    buffer_size: int = positive_int(100_000, "replay buffer capacity")
    learning_starts: int = positive_int(200, "env steps collected before the first update")
    her_strategy: str = choice("future", HER_STRATEGIES, "HER goal-selection strategy")
    her_k: int = positive_int(4, "relabelled goals per real transition")
    noise: str = choice("gaussian", NOISE_TYPES, "exploration noise process")
    noise_sigma: float = spec(0.1, "a number >= 0", lambda v: v >= 0, "exploration noise scale")


@dataclass
class ExpertConfig(AgentConfig):
    """[expert]: the demonstrator. ``algo = "scripted"`` is a proportional controller, no training."""

    algo: str = choice("td3", (*RL_ALGOS, "scripted"), "algorithm, or the scripted controller")
    timesteps: int = positive_int(5000, "env steps of training")
    gamma: float = open_unit(0.95, "the expert's own discount for its true-reward training")
    eval_episodes: int = positive_int(200, "deterministic evaluation episodes")
    check_every: int = non_negative(
        1000,
        "an integer",
        "every this many env steps, score the expert deterministically on check_episodes episodes of its "
        "own seeds and stop once its success reaches check_success (timesteps stays the cap); 0 = never",
    )
    check_episodes: int = positive_int(30, "episodes of each periodic check")
    check_success: float = spec(
        1.0, "a number in (0, 1]", lambda v: 0 < v <= 1, "success at a periodic check that ends training"
    )
    scripted_gain: float = positive(1.0, "gain of the scripted controller, in actions per 5 cm")
    style: str = choice(
        "none",
        STYLES,
        "a preference the task reward does not name; the expert optimises task reward - [style] cost x "
        "the style feature, and goals it could not keep the style for are resampled (see [style])",
    )


@dataclass
class StyleConfig:
    """[style]: the geometry of the styles (metres); used only when [expert] style is not "none"."""

    cost: float = positive(
        4.0, "cost per step where the style feature is 1 (rule broken), in units of the task's -1 per step"
    )
    above_margin: float = positive(0.05, "above: height over the goal kept while far from it")
    above_radius: float = positive(0.03, "above: horizontal distance to the goal below which it may descend")
    above_goal_z_max: float = positive(0.14, "above: goals higher than this are resampled")
    zone_center: list[float] = spec(
        [0.0, 0.0, 0.15],
        "3 numbers",
        lambda v: len(v) == 3,
        "avoid: centre of the keep-out sphere",
    )
    zone_radius: float = positive(0.05, "avoid: radius of the keep-out sphere")
    zone_goal_clearance: float = non_negative(
        0.04, "a number", "avoid: goals closer than this to the sphere's surface are resampled"
    )

    def geometry(self) -> StyleGeometry:
        return StyleGeometry(**{**dataclasses.asdict(self), "zone_center": tuple(self.zone_center)})


@dataclass
class DemosConfig:
    """[demos]: the demonstrations m."""

    episodes: int = positive_int(100, "expert episodes stored as demonstrations")
    goal_region: str = spec(
        "none",
        "'none' or like 'y >= 0' (x, y or z, >= or <=, metres)",
        lambda v: _parses_as_region(v),  # defined below the class
        "the demonstrations' (and the loop's mu estimates') goals: a goal shift; every policy is still "
        "scored on the whole workspace, goals inside (seen) and outside (unseen) the region apart",
    )
    source: str = spec(
        "expert",
        "'expert', a local Minari dataset id or a path ending in .npz",
        lambda v: bool(v) and not any(c.isspace() for c in v),
        "where the demonstrations come from: 'expert' (the expert stage's rollouts), a local Minari "
        "dataset id (`irl demos --export-minari` writes one) or a .npz of demos.npz's schema; imported, "
        "the first `episodes` of it are the demonstrations and no expert is made",
    )
    short_episodes: str = choice(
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

    map: str = choice("reach_rbf", tuple(FEATURE_MAPS), "feature map phi")
    gamma: float = open_unit(0.95, "discount of feature expectations and apprentice training")


@dataclass
class IrlConfig:
    """[irl]: the apprenticeship-learning loop."""

    methods: list[str] = spec(
        list(METHODS),
        "a list of " + ", ".join(METHODS) + ", each once",
        lambda v: all(m in METHODS for m in v) and len(set(v)) == len(v),
        "IRL methods the pipeline runs (empty: the baselines alone, e.g. more seeds of BC for a curve)",
    )
    epsilon: float = positive(0.02, "stop when the margin t <= epsilon")
    noise_floor_factor: float = non_negative(
        1.0,
        "a number",
        "stop also when t <= this x ||stderr(mu_E)|| / sqrt(k), mu_E's noise along one direction (it grows "
        "as demonstrations get fewer); 0: at epsilon only",
    )
    max_iterations: int = positive_int(4, "at most this many apprentices per method")
    mu_episodes: int = positive_int(100, "rollouts per apprentice to estimate its mu")
    mixture: str = choice(
        "nearest",
        MIXTURE_RULES,
        "the output mixture of max-margin and projection: the one nearest mu_E (Abbeel & Ng), or of those "
        "within twice mu_E's noise floor, the one the recovered reward (the mean of the apprentices' unit "
        "w) rates highest",
    )


@dataclass
class ApprenticeConfig(AgentConfig):
    """[apprentice]: the RL step inside the loop; its discount is [features].gamma."""

    timesteps: int = positive_int(2500, "env steps of an apprentice trained from scratch")
    learning_rate: float = positive(3e-3, "Adam learning rate")
    learning_starts: int = positive_int(100, "env steps collected before the first update")
    warm_start: bool = spec(
        True,
        "true or false",
        lambda v: True,
        "start apprentice i >= 2 from the earlier apprentice scoring best under w^(i), with a fresh buffer",
    )
    warm_start_timesteps: int = positive_int(1000, "env steps of a warm-started apprentice")
    warm_start_from: str = choice(
        "best",
        ("best", "nearest-of-best"),
        "which earlier apprentice a warm start begins from: the one scoring best under w^(i), or of those "
        "within noise of the best (twice the standard error of the difference) the one whose mu is "
        "nearest mu_E",
    )
    stop_gap: float = non_negative(
        0.1,
        "a number",
        "end an apprentice's training early once w.(mu_E - mu) of its last stop_episodes training episodes "
        "is at most this (unit w); 0 always trains the full budget",
    )
    stop_episodes: int = positive_int(5, "training episodes behind each early-stop check")
    extend_rounds: int = non_negative(
        0,
        "an integer",
        "at most this many rounds of warm_start_timesteps more env steps for an apprentice whose shortfall "
        "under its own w, on irl.mu_episodes check rollouts of their own seeds, exceeds what noise and "
        "stop_gap explain (each round warm from the apprentice itself, its buffer started afresh); 0 = none",
    )
    reuse_episodes: int = non_negative(
        20,
        "an integer",
        "episodes of iteration 0's random rollouts, rewards recomputed under w, that start the replay "
        "buffer of an apprentice trained from scratch (at most irl.mu_episodes); 0 = none",
    )
    demo_episodes: int = non_negative(
        0,
        "an integer",
        "demonstration episodes (the first ones, at most [demos] episodes), rewards under w, that start "
        "every apprentice's replay buffer, relabelled by HER like its own steps (Nair et al. 2018); 0 = none",
    )


@dataclass
class BCConfig:
    """[bc]: the behaviour-cloning baseline, an MLP from (observation, desired goal) to action."""

    net_arch: list[int] = spec(
        [64, 64], "a non-empty list of integers >= 1", lambda v: bool(v) and min(v) >= 1, "hidden layers"
    )
    learning_rate: float = positive(1e-3, "Adam learning rate")
    batch_size: int = positive_int(256, "minibatch size")
    epochs: int = positive_int(300, "at most this many passes over the training split")
    patience: int = positive_int(20, "stop after this many epochs without a better validation loss")
    validation_fraction: float = open_unit(0.2, "share of demonstration episodes held out")
    seed: int = spec(0, "an integer >= 0", lambda v: v >= 0, "seed of the split and the initial weights")


@dataclass
class TransferConfig:
    """[transfer]: each method's recovered reward trains a fresh agent (TD3 + HER unless ``algo`` says
    otherwise) in each of these envs, beside a yardstick on the true reward."""

    envs: list[str] = spec(
        ["PandaReach-v3", "PandaReachJoints-v3"],
        "a non-empty list of env ids",
        lambda v: bool(v) and len(set(v)) == len(v),
        "envs a fresh agent is trained in on each method's reward (the [apprentice] learner)",
    )
    reward: str = choice(
        "mean",
        TRANSFER_REWARDS,
        "each method's w: the mean of its apprentices' unit w's, that of the apprentice with the largest "
        "mixture weight, or the last apprentice's",
    )
    timesteps: int = positive_int(7500, "env steps of each fresh agent, from scratch")
    learning_rate: float = positive(
        1e-3, "Adam learning rate of the fresh agents (the rest of the learner is [apprentice]'s)"
    )
    seed: int = spec(0, "an integer >= 0", lambda v: v >= 0, "root of the fresh agents' own seeds")
    algo: str = choice(
        "td3",
        TRANSFER_ALGOS,
        "learner of the fresh agents and their yardstick, with HER and the rest of [apprentice]'s settings "
        "(sac, tqc: no action noise; their entropy explores)",
    )
    net_arch: list[int] = spec(
        [],
        "[] or a list of integers >= 1",
        lambda v: all(isinstance(n, int) and n >= 1 for n in v),
        "hidden layers of the fresh agents and their yardstick; []: [apprentice] net_arch (a learner from "
        "scratch on 30,000 steps may want wider ones than a warm-started apprentice)",
    )
    gradient_steps: int = spec(
        -1,
        "-1 or an integer >= 1",
        lambda v: isinstance(v, int) and (v == -1 or v >= 1),
        "gradient steps in each update of the fresh agents and their yardstick; -1: [apprentice]'s",
    )
    joint_algo: str = spec(
        "",
        "'' or one of " + ", ".join(TRANSFER_ALGOS),
        lambda v: v in ("", *TRANSFER_ALGOS),
        "in joint control (PandaReachJoints-v3) the learner instead of algo; '': algo (joint control may "
        "want another learner than end-effector control)",
    )
    joint_net_arch: list[int] = spec(
        [],
        "[] or a list of integers >= 1",
        lambda v: all(isinstance(n, int) and n >= 1 for n in v),
        "in joint control the hidden layers instead of net_arch; []: as net_arch says",
    )
    joint_gradient_steps: int = spec(
        -1,
        "-1 or an integer >= 1",
        lambda v: isinstance(v, int) and (v == -1 or v >= 1),
        "in joint control the gradient steps of each update instead of gradient_steps; -1: as "
        "gradient_steps says",
    )
    joint_reward_scale: float = positive(
        1.0,
        "in joint control every fresh agent's reward (each method's w, the yardstick's w*, AIRL's) times "
        "this: the same rewards, on another scale for the learner's entropy bonus and critic; 1: as they are",
    )
    joint_target_entropy_per_dim: float = spec(
        -1.0,
        "a number < 0",
        lambda v: v < 0,
        "in joint control the entropy target of SAC, TQC and CrossQ, per action dimension; -1: their own "
        "(minus the action dimension); lower keeps the learner's policy nearer its mean",
    )
    joint_initial_entropy_coef: float = spec(
        -1.0,
        "-1 or a number > 0",
        lambda v: v == -1 or v > 0,
        "in joint control where the tuned entropy coefficient of SAC, TQC and CrossQ starts; -1: their "
        "own 1.0 (under avoid's unit reward the entropy bonus then outweighs reaching for 10,000 steps)",
    )
    joint_angles: bool = spec(
        False,
        "true or false",
        lambda v: isinstance(v, bool),
        "in joint control (PandaReachJoints-v3) the observation also holds the arm's 7 joint angles",
    )
    joint_hold: bool = spec(
        False,
        "true or false",
        lambda v: isinstance(v, bool),
        "in joint control every fresh agent, acting greedily, stays still (action 0) wherever its own "
        "critic rates staying at least as high as its action: the arm stops at the goal instead of "
        "wandering out through its null space",
    )
    joint_hold_margin: float = spec(
        0.0,
        "a number >= 0 and < 1",
        lambda v: 0 <= v < 1,
        "with joint_hold: stay also where the critic rates its action higher by less than this share of "
        "that action's value; 0: only where staying is rated as high",
    )
    start_box: list[list[float]] = spec(
        [],
        "[] or [[x, y, z], [x, y, z]], a low corner below a high one, metres",
        lambda v: v == [] or (len(v) == 2 and all(len(c) == 3 for c in v) and all(map(_le, *v))),
        "[]: panda-gym's one start pose; else every episode of the fresh agents starts with the end-effector "
        "at a point of this box drawn from its reset seed (where the style can be kept), goals unchanged",
    )
    fine_tune: bool = spec(
        False,
        "true or false",
        lambda v: isinstance(v, bool),
        "also, in each env, train a task-only agent on the task reward and fine-tune it on each reward for "
        "timesteps more (the same learner)",
    )
    fresh: bool = spec(
        True,
        "true or false",
        lambda v: isinstance(v, bool),
        "train a fresh agent from scratch on each reward in each env; false: the fine-tunes alone (with "
        "fine_tune)",
    )
    fine_tune_from: str = spec(
        "",
        "'' or the path of a saved model (.zip)",
        lambda v: isinstance(v, str),
        "with fine_tune: fine-tune this agent (of [transfer] algo and net_arch, [apprentice] backend, made "
        "for the one env of [transfer] envs) instead of training the task-only agent; '': train it",
    )
    recovered: bool = spec(
        True,
        "true or false",
        lambda v: isinstance(v, bool),
        "train agents on each method's recovered reward (false: the yardstick alone, to choose a learner)",
    )

    def learner_in(self, env_id: str) -> dict[str, Any]:
        """algo, net_arch, gradient_steps, reward_scale, target_entropy_per_dim, initial_entropy_coef, hold
        and hold_margin of the fresh agents in ``env_id``, as set: in joint control the joint_ keys that
        are set replace them."""
        values = {
            "algo": self.algo,
            "net_arch": self.net_arch,
            "gradient_steps": self.gradient_steps,
            "reward_scale": 1.0,
            "target_entropy_per_dim": -1.0,
            "initial_entropy_coef": -1.0,
            "hold": False,
            "hold_margin": 0.0,
        }
        if env_id in JOINT_CONTROL_ENVS:
            own = {
                "algo": self.joint_algo,
                "net_arch": self.joint_net_arch,
                "gradient_steps": self.joint_gradient_steps,
                "reward_scale": self.joint_reward_scale,
                "target_entropy_per_dim": self.joint_target_entropy_per_dim,
                "initial_entropy_coef": self.joint_initial_entropy_coef,
                "hold": self.joint_hold,
                "hold_margin": self.joint_hold_margin,
            }
            values |= {key: value for key, value in own.items() if value not in ("", [], -1)}
        return values


def _le(low: float, high: float) -> bool:
    return low <= high


def _budgets(v: Any) -> bool:
    ints = bool(v) and all(isinstance(b, int) and not isinstance(b, bool) for b in v)
    return ints and v[0] >= PEER_ROUND_STEPS and all(a < b for a, b in zip(v, v[1:], strict=False))


@dataclass
class PeersConfig:
    """[peers]: GAIL and AIRL on the run's demonstrations (`irl peers`, an optional extra): imitation's,
    with its own generator, and on the apprentices' learner with HER (``gail-her``, ``airl-her``)."""

    methods: list[str] = spec(
        list(PEER_METHODS),
        "a list of " + ", ".join(PEER_METHODS),
        lambda v: all(m in PEER_METHODS for m in v) and len(set(v)) == len(v),
        "adversarial imitation methods `irl peers` trains: imitation's (gail, airl) and the same on "
        "[apprentice]'s learner, over phi, relabelled by HER (gail-her, airl-her); empty: the yardstick only",
    )
    yardstick: bool = spec(
        True,
        "true or false",
        lambda v: isinstance(v, bool),
        "also train each learner of the methods on the true reward, the same budgets (needs no imitation); "
        "with no method, imitation's generator",
    )
    budgets: list[int] = spec(
        [20480, 81920],
        f"increasing integers, the first >= {PEER_ROUND_STEPS} (one round of the generator)",
        _budgets,
        "generator env steps at which each method's policy is kept and scored; the last: all its training",
    )
    generator: str = choice(
        "ppo", PEER_GENERATORS, "the generator's RL algorithm: PPO as in imitation's benchmark, or SAC"
    )
    seed: int = spec(0, "an integer >= 0", lambda v: v >= 0, "root of the adversarial learners' own seeds")
    her_timesteps: int = positive_int(
        20000, "env steps of gail-her and airl-her (and their yardstick): [apprentice]'s learner from scratch"
    )
    her_round: int = positive_int(
        1000, "gail-her, airl-her: learner env steps between the discriminator's rounds of updates"
    )
    her_disc_updates: int = positive_int(
        20,
        "gail-her, airl-her: discriminator steps each round, each on [apprentice] batch_size "
        "demonstration transitions against as many of the learner's",
    )


@dataclass
class EvaluateConfig:
    """[evaluate]: scoring on the true task."""

    episodes: int = positive_int(200, "deterministic episodes per policy")
    apprentices: str = choice(
        "mixtures",
        EVALUATED_APPRENTICES,
        "which apprentices play the evaluation episodes: those that play in their method's mixture (the "
        "others are scored on the episodes of their mu estimate; under a [demos] goal_region all play), "
        "or all",
    )


@dataclass
class ReportConfig:
    """[report]: figures and clips."""

    path_episodes: int = positive_int(4, "episodes drawn in the end-effector path figure")
    videos: int = spec(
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
