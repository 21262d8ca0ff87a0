"""The transfer stage: each method's recovered reward trains a fresh agent somewhere else.

For every method and every env of ``[transfer] envs``, an agent of ``[transfer] algo`` (TD3, DDPG, SAC or
TQC, with HER) learns from scratch (no warm start, no reused buffer, a seed of its own) on r = w . phi,
and is scored like every policy in ``evaluate``: true success, return, style metrics, and seen against
unseen goals under a ``[demos] goal_region``. ``[transfer] joint_angles`` puts the arm's joint angles
in joint control's observation; ``[transfer] start_box`` draws each episode's start (training and
scoring alike; a box the arm cannot reach is refused before any training).

Fine-tuned transfer (``[transfer] fine_tune``). A user with a working reacher in an env fine-tunes it on a
recovered reward. In each env the same learner first trains a task-only agent on the env's own task
reward (success - 1, no style; the same budget), then each reward (the methods' and the true one) trains
a copy of it for the same budget more: its networks, a fresh optimiser and replay buffer (see
:func:`experts.training.start_from_policy`). With ``[transfer] fine_tune_from`` the user's own agent
takes the task-only agent's place: checked against the env, the learner and its networks before any
training, copied in, scored as it is, and fine-tuned the same way. ``[transfer] fresh = false`` trains
the fine-tunes alone (no agent from scratch): what the user with a reacher wants, for little more than
half the agents.

Which w (``[transfer] reward``). The loop trains each apprentice on one w, and after the first those
w's are corrections relative to the policies found so far: a warm-started apprentice needs only to be
pushed away from what it already does. Measured on ``configs/reach.toml``, the w of the apprentice with
the largest mixture weight, (0.27, -0.79, 0.41, 0.37) (it penalises the 5 cm RBF: apprentice 2 was warm
from a reacher), trains no reacher from scratch (success 0.005, 0.010, 0.000). The default, ``"mean"``,
is the mean of the unit w's of every apprentice: it keeps what each step of the loop added, and for
MWAL it is the average strategy of the reward player, the game's approximate equilibrium reward.
``"largest-lambda"`` (ties: the later apprentice) and ``"last"`` are the alternatives.

The yardstick. Beside the methods' agents, each env gets one more trained the same way on the *true*
reward over the same map (the task's sparse reward, plus the style's cost in a style run: r* = w* . phi
+ c, unit-normalised like every w here). What a recovered reward is worth is read against it: a fresh
agent that fails where the true reward's agent also fails shows the learner's limit, not the reward's.

AIRL's reward. Where ``irl peers`` has trained the same-learner AIRL (``airl-her``), its discriminator's
state-only reward g(phi(s')) (see :mod:`experts.adversarial_her`) trains one more agent in each env, as a
recovered reward does (``airl-her``; it needs imitation, ``make install-peers``): a reward an
adversarial method recovered, read against the same yardstick.
"""

import dataclasses
import functools
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from common.errors import UserError
from common.files import (
    content_key,
    copy_file,
    file_digest,
    finished_with_key,
    staged_folder,
)
from common.records import write_record
from experts.rollouts import RolloutRunner
from experts.seeding import Stream, episode_seeds, transfer_seed
from features import LinearReward
from irl.config import JOINT_CONTROL_ENVS, Config
from irl.pipeline.evaluate import score_as_they_are, true_task_scores
from irl.pipeline.freshness import Log
from irl.pipeline.history import load_history, transfer_weights
from irl.pipeline.job import StageJob
from irl.pipeline.rundir import (
    AIRL_SAME_LEARNER,
    FINE_TUNED,
    SCRATCH,
    TASK_ONLY_AGENT,
    TRUE_REWARD_AGENT,
    RunPaths,
    transfer_agent_name,
)
from irl.pipeline.schemas import Scores, TransferResults, scores_from
from irl.pipeline.wiring import (
    env_settings,
    env_variant,
    feature_map_of,
    rollout_runner,
    stage_learner,
    transfer_settings,
    true_weights,
)

if TYPE_CHECKING:
    from experts.envs import RewardFn

#: [transfer] keys added after the first agents were kept, with the values those agents were made with:
#: a key at that value is left out of the agent's digest, so those agents stay reusable.
_LATER_KEYS = {
    "algo": "td3",
    "joint_angles": False,
    "start_box": [],
    "net_arch": [],
    "gradient_steps": -1,
    "reward_scale": 1.0,
    "target_entropy_per_dim": -1.0,
    "initial_entropy_coef": -1.0,
    "hold": False,
    "hold_margin": 0.0,
}
#: The same for [apprentice] keys: the learner's library and update rhythm.
_LATER_APPRENTICE_KEYS = {"backend": "sb3", "train_freq": 1, "gradient_steps": -1}
#: [apprentice] keys of the IRL loop alone, which no transferred agent reads.
_LOOP_ONLY_APPRENTICE_KEYS = ("demo_episodes", "warm_start_from", "extend_rounds")


@dataclass(frozen=True)
class _Agent:
    """One agent the stage trains in an env: on which reward, from what."""

    method: str  # an IRL method, AIRL_SAME_LEARNER, the yardstick (TRUE_REWARD_AGENT) or TASK_ONLY_AGENT
    w: np.ndarray | None  # None: the env's own task reward (the task-only agent), or the discriminator's
    start: str = SCRATCH
    discriminator: Path | None = None  # AIRL_SAME_LEARNER's: its reward is this discriminator's g

    @property
    def name(self) -> str:
        return transfer_agent_name(self.method, self.start)


def _agent_key(config: Config, agent: _Agent, env_id: str, source_key: str | None) -> str:
    """Everything a transferred agent depends on, as a digest: a finished agent is reused only if equal."""
    sections = config.to_dict()
    learner = {k: sections["transfer"][k] for k in ("timesteps", "learning_rate", "seed")}
    variant = env_variant(config, env_id)
    later = {
        **config.transfer.learner_in(env_id),  # algo, net_arch, gradient_steps, reward_scale: this env's
        "joint_angles": variant.joint_angles,
        "start_box": config.transfer.start_box,
    }
    learner |= {k: v for k, v in later.items() if v != _LATER_KEYS[k]}
    apprentice = {
        k: v
        for k, v in sections["apprentice"].items()
        if k not in _LOOP_ONLY_APPRENTICE_KEYS
        and (k not in _LATER_APPRENTICE_KEYS or v != _LATER_APPRENTICE_KEYS[k])
    }
    record = {
        "method": agent.method,
        "env_id": env_id,
        # [transfer] envs and reward only choose which agents there are
        "w": _reward_key(agent),
        "config": {
            **{k: sections[k] for k in ("run", "style", "features")},
            "apprentice": apprentice,
            "transfer": learner,
        },
        "style": config.expert.style,
        "episodes": config.evaluate.episodes,
        "region": config.demos.goal_region,
    }
    if agent.start != SCRATCH:
        record["fine_tuned_from"] = source_key  # the task-only agent it starts from, by its own key
    return content_key(record)


def _reward_key(agent: _Agent) -> Any:
    if agent.discriminator is not None:
        return {"discriminator": file_digest(agent.discriminator)}
    return "task reward" if agent.w is None else np.round(agent.w, 9).tolist()


def _reward(config: Config, agent: _Agent, scale: float = 1.0) -> "RewardFn | None":
    """What ``agent`` trains on: its w's reward or the AIRL discriminator's, times ``scale``, or (None)
    the env's own."""
    if agent.discriminator is not None:
        from experts.adversarial_her import Discriminator

        disc = Discriminator.load(
            agent.discriminator, agent.method, feature_map_of(config), config.features.gamma
        )
        return disc.reward if scale == 1.0 else functools.partial(_times, scale, disc.reward)
    if agent.w is None:
        return None
    return LinearReward.for_apprentice(feature_map_of(config), agent.w).scaled(scale)


def _times(scale: float, reward: "RewardFn", achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
    return scale * reward(achieved, desired)


def _train_and_score(
    config: Config,
    paths: RunPaths,
    agent: _Agent,
    runner: RolloutRunner,
    log: Log,
    source: Scores | None = None,
) -> Scores:
    """Train one agent in the env of ``runner`` on ``agent``'s reward, from scratch or (a fine-tune) from
    the networks of ``source``'s model, and score it there; its folder appears whole."""
    from experts.policies import Saved
    from experts.training import save_model, train

    cfg, run, env_id = config.transfer, config.run, runner.env_id
    folder = paths.transfer_agent(agent.name, env_id)
    key = _agent_key(config, agent, env_id, None if source is None else source.key)
    if (done := finished_with_key(folder, key, "transfer metrics", "transfer --force")) is not None:
        log(f"transfer: {agent.name} in {env_id}: finished earlier; reused")
        return scores_from(done, str(folder / "metrics.json"))
    own = cfg.learner_in(env_id)
    scale = own["reward_scale"]
    reward = _reward(config, agent, scale)
    settings = transfer_settings(config, env_id)
    seed = transfer_seed(cfg.seed, agent.name, env_id)
    on = "the task reward" if reward is None else "AIRL's reward"
    if agent.w is not None:
        on = f"w = {np.round(agent.w, 3).tolist()}"
    start_from = "from scratch" if source is None else "from the task-only agent"
    if scale != 1.0 and reward is not None:
        on += f", times {scale:g}"
    log(f"transfer: {agent.name} in {env_id}: {settings.learner}, {start_from} on {on}")
    start = time.perf_counter()
    model, metrics = train(
        settings,
        env_settings(
            config, Stream.TRANSFER_TRAIN, seed, reward_fn=reward, env_id=env_id, variant=runner.variant
        ),
        init_from=None if source is None else paths.transfer_agent(TASK_ONLY_AGENT, env_id) / "model.zip",
    )
    with staged_folder(folder) as staging:
        save_model(model, staging / "model.zip")
        seeds = episode_seeds(Stream.EVALUATION, run.seed, config.evaluate.episodes)
        episodes = runner.run(Saved(staging / "model.zip", own["hold"], own["hold_margin"]), seeds)
        result = dataclasses.replace(
            true_task_scores(config, episodes),
            key=key,
            method=agent.method,
            start=agent.start,
            env_id=env_id,
            seed=seed,
            w=reward.w.tolist() if isinstance(reward, LinearReward) else None,
            **metrics,
            wall_s=round(time.perf_counter() - start, 3),
        )
        write_record(staging / "metrics.json", result)
    log(
        f"transfer: {agent.name} in {env_id}: success {result.success_rate:.3f} "
        f"({metrics['timesteps']} env steps, {result.wall_s:.0f} s)"
    )
    return result


def check_start_box(config: Config) -> None:
    """A [transfer] start_box the arm cannot reach in every env (or with no expert to play there) is a
    user error, before any training."""
    from experts.envs import unreachable_corner

    if not config.transfer.start_box:
        return
    if config.demos.imported:
        raise UserError(
            "transfer.start_box scores the run's expert with other starts, and an imported dataset has no "
            "expert to play; leave start_box = []"
        )
    for env_id in config.transfer.envs:
        box = env_variant(config, env_id).starts
        assert box is not None
        problem = unreachable_corner(env_id, box)
        if problem is not None:
            raise UserError(f"transfer.start_box = {config.transfer.start_box}: {problem}; shrink the box")


def check_fine_tune_source(config: Config) -> None:
    """A [transfer] fine_tune_from that is missing, not an agent of [transfer] algo, or made for another
    observation, action space or network than the one env's is a user error, before any training."""
    from experts.envs import make_env
    from experts.learners import backend_and_algo
    from experts.training import load_model

    cfg = config.transfer
    if not cfg.fine_tune_from:
        return
    path, (env_id,) = Path(cfg.fine_tune_from), cfg.envs
    named = f"transfer.fine_tune_from = {cfg.fine_tune_from!r}"
    if not path.is_file():
        raise UserError(f"{named} does not exist; give the path of a saved agent (.zip), or '' to train one")
    model = load_model(path)
    env = make_env(
        env_settings(config, Stream.TRANSFER_TRAIN, 0, env_id=env_id, variant=env_variant(config, env_id))
    )
    wrong = [k for k in ("observation_space", "action_space") if getattr(model, k) != getattr(env, k)]
    env.close()
    if wrong:
        space = wrong[0].replace("_", " ")
        raise UserError(f"{named} has another {space} than {env_id}'s; give an agent made for {env_id}")
    backend, algo = backend_and_algo(model)
    settings = transfer_settings(config, env_id)
    if algo != settings.algo:
        key = "transfer.algo" if settings.algo == cfg.algo else "transfer.joint_algo"  # the key that set it
        raise UserError(
            f"{named} is a {algo.upper()} agent and {key} = {settings.algo!r}; set {key} = {algo!r}"
        )
    if backend != config.apprentice.backend:
        raise UserError(
            f"{named} was trained by {backend} and apprentice.backend = {config.apprentice.backend!r}; "
            f"set apprentice.backend = {backend!r}"
        )
    layers, wanted = list(model.policy_kwargs.get("net_arch", [])), list(settings.net_arch)
    if layers != wanted:
        key = "transfer.joint_net_arch" if env_id in JOINT_CONTROL_ENVS else "transfer.net_arch"
        raise UserError(
            f"{named} has hidden layers {layers} and the transfer agents {wanted}; set {key} = {layers}"
        )


def _given_source(config: Config, paths: RunPaths, runner: RolloutRunner, log: Log) -> Scores:
    """[transfer] fine_tune_from, copied in as the env's fine-tune source and scored as it is there;
    keyed on the file's content, so an edited file is taken again (and its fine-tunes retrained)."""
    from experts.policies import Saved

    path, env_id = Path(config.transfer.fine_tune_from), runner.env_id
    folder = paths.transfer_agent(TASK_ONLY_AGENT, env_id)
    sections = config.to_dict()
    own = config.transfer.learner_in(env_id)
    hold, margin = own["hold"], own["hold_margin"]
    variant = {"joint_angles": runner.variant.joint_angles, "start_box": config.transfer.start_box}
    if hold:  # later keys: off, older keys stand
        variant |= {"hold": True} | ({"hold_margin": margin} if margin else {})
    key = content_key(
        {
            "given": file_digest(path),
            "env_id": env_id,
            "config": {k: sections[k] for k in ("run", "style")},
            "variant": variant,
            "style": config.expert.style,
            "episodes": config.evaluate.episodes,
            "region": config.demos.goal_region,
        }
    )
    if (done := finished_with_key(folder, key, "transfer metrics", "transfer --force")) is not None:
        log(f"transfer: {path} in {env_id}: taken earlier; reused")
        return scores_from(done, str(folder / "metrics.json"))
    log(f"transfer: {path} in {env_id}: the agent to fine-tune, scored as it is")
    with staged_folder(folder) as staging:
        copy_file(path, staging / "model.zip")
        seeds = episode_seeds(Stream.EVALUATION, config.run.seed, config.evaluate.episodes)
        episodes = runner.run(Saved(staging / "model.zip", hold, margin), seeds)
        result = dataclasses.replace(
            true_task_scores(config, episodes),
            key=key,
            method=TASK_ONLY_AGENT,
            start=SCRATCH,
            given=str(path),
            env_id=env_id,
            timesteps=0,
        )
        write_record(staging / "metrics.json", result)
    log(f"transfer: {path} in {env_id}: success {result.success_rate:.3f} as it is")
    return result


def run_transfer(job: StageJob) -> None:
    """Every method's reward and the true one, a fresh agent each per env of [transfer] envs ->
    ``transfer/results.json``."""
    config, paths, log = job.config, job.paths, job.log
    methods = list(config.irl.methods)
    if job.force and paths.transfer_dir.exists():
        shutil.rmtree(paths.transfer_dir)
    check_start_box(config)
    check_fine_tune_source(config)
    cfg = config.transfer
    rewards = {
        m: transfer_weights(load_history(paths.history(m), m), cfg.reward) for m in methods if cfg.recovered
    }
    trained = [_Agent(m, w) for m, (_, w) in rewards.items()]
    if cfg.recovered and (airl := paths.airl_discriminator()) is not None:
        trained.append(_Agent(AIRL_SAME_LEARNER, None, discriminator=airl))
        _reward(config, trained[-1])  # an unreadable file stops here, before any training
    trained.append(_Agent(TRUE_REWARD_AGENT, true_weights(config)[0]))  # the yardstick: w* of r*
    indices = {m: i for m, (i, _) in rewards.items()}  # the apprentices each method's w is made from
    agents: list[Scores] = []
    as_they_are: dict[str, dict[str, Scores]] = {}
    for env_id in cfg.envs:  # one pool of rollout workers per env, for all its agents
        with rollout_runner(config, env_id=env_id, variant=env_variant(config, env_id)) as runner:
            if cfg.start_box and env_id not in JOINT_CONTROL_ENVS:  # where the run's policies can act
                log(f"transfer: the run's policies as they are in {env_id}, starts drawn in the box")
                as_they_are[env_id] = score_as_they_are(config, paths, runner, log)
            for agent in trained if cfg.fresh else []:  # fresh = false: the fine-tunes alone
                result = _train_and_score(config, paths, agent, runner, log)
                agents.append(dataclasses.replace(result, from_apprentices=indices.get(agent.method, [])))
            if not cfg.fine_tune:
                continue
            if cfg.fine_tune_from:
                source = _given_source(config, paths, runner, log)
            else:
                source = _train_and_score(config, paths, _Agent(TASK_ONLY_AGENT, None), runner, log)
            agents.append(dataclasses.replace(source, from_apprentices=[]))
            for agent in trained:
                tuning = dataclasses.replace(agent, start=FINE_TUNED)
                tuned = _train_and_score(config, paths, tuning, runner, log, source)
                agents.append(dataclasses.replace(tuned, from_apprentices=indices.get(agent.method, [])))
    results = TransferResults(
        envs=list(cfg.envs),
        timesteps=cfg.timesteps,
        reward=cfg.reward,
        agents=tuple(agents),
        algo=cfg.algo,
        learner=stage_learner("transfer", config) or "",
        joint_angles=cfg.joint_angles,
        start_box=cfg.start_box,
        fine_tune=cfg.fine_tune,
        fine_tune_from=cfg.fine_tune_from,
        as_they_are=as_they_are,
    )
    write_record(paths.transfer_results, results)
    log(f"transfer: {len(agents)} agents -> {paths.transfer_results}")
