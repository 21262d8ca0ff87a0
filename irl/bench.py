"""``irl bench``: where the pipeline spends its time, each figure next to its baseline in one process.

1. Feature-expectation rollouts: the raw env with random actions in one process per core (the ceiling),
   a plain one-env loop and the project's estimator (lockstep envs with batched inference, spread over
   worker processes), each as a fraction of the ceiling.
2. Training: SB3 TD3 + HER env steps per second, the gradient step and HER's sampling in ms, against the
   plain-torch update of the same networks (the training ceiling); then every learner's training env
   steps per second (SB3 or sbx, each algorithm, train_freq) as a ratio to SB3 TD3's, in this process.
3. Expert training: env steps and training seconds until deterministic success first reaches 0.95.
4. The IRL loop: apprentice env steps and seconds until the mixture meets the quality bar, training every
   apprentice from scratch for its full budget against the run's own strategy (reused random episodes,
   warm starts, early stop).
5. The whole pipeline of the run's config on a fresh folder: wall time and env steps per stage.
"""

import dataclasses
import multiprocessing
import os
import shutil
import tempfile
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

from common.errors import UserError
from common.files import read_json, write_json
from experts.ceiling import plain_step_ms
from experts.envs import EnvSettings, make_base_env, make_env
from experts.episodes import Episodes
from experts.policies import PolicySpec, Saved, SB3Policy
from experts.rollouts import RolloutRunner
from experts.seeding import Stream, episode_seeds
from experts.training import build_model, save_model, training_env
from irl.config import Config
from irl.maths.mixture import fit_mixture
from irl.pipeline.expert import train_expert
from irl.pipeline.freshness import Log
from irl.pipeline.history import load_history
from irl.pipeline.records import require
from irl.pipeline.rundir import RunPaths
from irl.pipeline.schemas import HistoryRecord
from irl.pipeline.wiring import agent_settings
from irl.runner import load_run, needed, prepare_run, run_pipeline, run_stage, stage_status
from irl.stages import BY_NAME

QUALITY_SUCCESS, QUALITY_DISTANCE = (
    0.9,
    0.1,
)  # the default config's bar: success, ||mu_E - mu_mix|| / ||mu_E||


@dataclasses.dataclass(frozen=True)
class BenchSizes:
    rollout_episodes: int
    expert_check_every: int
    expert_max_steps: int
    check_episodes: int
    training_steps: int  # env steps of apprentice training timed after its buffer is filled
    gradient_steps: int  # gradient steps (and HER samples, and plain-torch updates) timed
    learner_rounds: int = 1  # the learners' table times every learner in turn, this many times over


FULL = BenchSizes(200, 1000, 10_000, 100, training_steps=2000, gradient_steps=1000, learner_rounds=3)
QUICK = BenchSizes(16, 100, 200, 8, training_steps=100, gradient_steps=20, learner_rounds=2)


def _raw_env_seconds(env_id: str, horizon: int, steps: int, seed: int) -> float:
    """Seconds for ``steps`` steps of the bare panda-gym env with random actions (a reset every horizon)."""
    env = make_base_env(env_id)
    env.action_space.seed(seed)
    env.reset(seed=seed)
    start = time.perf_counter()
    for step in range(1, steps + 1):
        env.step(env.action_space.sample())
        if step % horizon == 0:
            env.reset()
    elapsed = time.perf_counter() - start
    env.close()
    return elapsed


def raw_env_ceiling(env_id: str, horizon: int, steps: int, processes: int) -> float:
    """Env steps/s of the bare env, random actions, no policy, ``processes`` processes at once.

    The most any rollout on this machine can do; each process counts only its stepping, not its start.
    """
    with ProcessPoolExecutor(processes, mp_context=multiprocessing.get_context("spawn")) as pool:
        jobs = [pool.submit(_raw_env_seconds, env_id, horizon, steps, i) for i in range(processes)]
        seconds = [job.result() for job in jobs]
    return processes * steps / max(seconds)


def bench_rollouts(config: Config, sizes: BenchSizes, log: Log) -> dict[str, Any]:
    """Env steps/s of the raw env (one process per core), a one-env loop and the project's estimator.

    The last two roll out the same untrained TD3 policy; every figure is also given as a fraction of
    the raw env's ceiling measured in the same run.
    """
    run = config.run
    cores = len(os.sched_getaffinity(0))
    episodes = sizes.rollout_episodes
    ceiling = raw_env_ceiling(run.env_id, run.horizon, episodes * run.horizon // cores, cores)
    seeds = episode_seeds(Stream.EVALUATION, run.seed, episodes)
    with tempfile.TemporaryDirectory() as tmp:
        settings = agent_settings(config.apprentice, config.features.gamma)
        training = EnvSettings(run.env_id, run.horizon, Stream.APPRENTICE_TRAIN, 0)
        model = build_model(settings, training_env(training), seed=0)
        path = Path(tmp) / "policy.zip"
        save_model(model, path)
        policy = SB3Policy(model)
        env = make_env(EnvSettings(run.env_id, run.horizon, Stream.EVALUATION, 0))
        start = time.perf_counter()
        for seed in seeds:
            obs, _ = env.reset(seed=int(seed))
            for _ in range(run.horizon):
                obs, *_ = env.step(policy({k: v[None] for k, v in obs.items()})[0])
        baseline_s = time.perf_counter() - start
        env.close()
        with RolloutRunner(run.env_id, run.horizon, workers=config.compute.workers) as runner:
            # Start every worker and load the model in it: a chunk per worker, twice over.
            warm_up = seeds[: 2 * runner.n_envs * runner.workers]
            start = time.perf_counter()
            runner.run(Saved(path), warm_up)
            startup_s = time.perf_counter() - start
            runner.run(Saved(path), warm_up)
            start = time.perf_counter()
            runner.run(Saved(path), seeds)
            estimator_s = time.perf_counter() - start
    steps = len(seeds) * run.horizon
    result = {
        "episodes": len(seeds),
        "ceiling_steps_per_s": ceiling,
        "ceiling_processes": cores,
        "baseline_steps_per_s": steps / baseline_s,
        "estimator_steps_per_s": steps / estimator_s,
        "baseline_of_ceiling": steps / baseline_s / ceiling,
        "estimator_of_ceiling": steps / estimator_s / ceiling,
        "speedup": baseline_s / estimator_s,
        "estimator_startup_s": startup_s,
        "workers": config.compute.workers,
    }
    log(
        f"bench rollouts: {result['estimator_steps_per_s']:.0f} env steps/s, "
        f"{result['estimator_of_ceiling']:.2f} of the raw env's {ceiling:.0f} ({cores} processes); "
        f"one-env loop {result['baseline_steps_per_s']:.0f} ({result['speedup']:.2f}x)"
    )
    return result


def mixture_episodes(
    runner: RolloutRunner, policies: Sequence[PolicySpec], lam: np.ndarray, seeds: np.ndarray, rng: Any
) -> Episodes:
    """Run a mixture by rollouts (the benchmark checks its bar this way): each episode is played by
    one component drawn with probability lam."""
    choice = rng.choice(len(policies), size=len(seeds), p=lam)
    parts, order = [], []
    for j, policy in enumerate(policies):
        mine = np.flatnonzero(choice == j)
        if mine.size:
            parts.append(runner.run(policy, seeds[mine]))
            order.append(mine)
    episodes = Episodes.concatenate(parts)
    restore = np.argsort(np.concatenate(order))
    return episodes.take(restore)


#: The baseline learner every other is measured against: SB3 TD3 + HER, one gradient step per env step.
BASELINE_LEARNER = ("sb3", "td3", 1)
#: Learners measured beside it (backend, algo, train_freq); the run's own apprentice learner is added.
BENCH_LEARNERS = [
    BASELINE_LEARNER,
    ("sbx", "td3", 1),
    ("sbx", "td3", 4),
    ("sbx", "td3", 8),
    ("sbx", "sac", 4),
    ("sbx", "tqc", 4),
    ("sbx", "crossq", 1),
]


def _learner_settings(
    config: Config, backend: str, algo: str, train_freq: int, gradient_steps: int = -1
) -> Any:
    settings = agent_settings(config.apprentice, config.features.gamma)
    return dataclasses.replace(
        settings, backend=backend, algo=algo, train_freq=train_freq, gradient_steps=gradient_steps
    )


def _warmed_model(settings: Any, config: Config) -> tuple[OffPolicyAlgorithm, Any]:
    """A model of ``settings`` and its env (the caller closes it), after a warm-up that fills the buffer
    past ``learning_starts`` and runs (so compiles) the update."""
    run = config.run
    env = training_env(EnvSettings(run.env_id, run.horizon, Stream.APPRENTICE_TRAIN, 0))
    model = build_model(settings, env, seed=0)
    assert isinstance(model, OffPolicyAlgorithm) and model.replay_buffer is not None
    model.learn(total_timesteps=settings.learning_starts + settings.batch_size)
    return model, env


def _steps_per_s(model: OffPolicyAlgorithm, steps: int) -> float:
    """Env steps/s of ``steps`` more steps of training."""
    start = time.perf_counter()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - start)


def _timed_training(settings: Any, config: Config, steps: int) -> tuple[OffPolicyAlgorithm, Any, float]:
    """A warmed model of ``settings``, its env (the caller closes it) and its env steps/s over ``steps``
    steps of training."""
    model, env = _warmed_model(settings, config)
    return model, env, _steps_per_s(model, steps)


def bench_learners(config: Config, sizes: BenchSizes, log: Log) -> list[dict[str, Any]]:
    """Training env steps/s of each learner with the apprentice's networks, batch and HER, side by side
    in this process, each as a ratio to :data:`BASELINE_LEARNER`.

    The learners are timed in turn, ``sizes.learner_rounds`` times over, and each ratio is the median
    over rounds of the ratio to the baseline's time in the same round: a shared machine's load drifts
    over minutes, which a single pass would read as one learner being faster than another.
    """
    apprentice = config.apprentice
    own = (apprentice.backend, apprentice.algo, apprentice.train_freq, apprentice.gradient_steps)
    learners = [(*learner, -1) for learner in BENCH_LEARNERS]
    learners += [own] if own not in learners else []
    all_settings = [_learner_settings(config, *learner) for learner in learners]
    warmed = [_warmed_model(settings, config) for settings in all_settings]
    rates = np.array(
        [
            [_steps_per_s(model, sizes.training_steps) for model, _ in warmed]
            for _ in range(sizes.learner_rounds)
        ]
    )
    for _, env in warmed:
        env.close()
    ratios = np.median(rates / rates[:, :1], axis=0)
    rows = [
        {
            "learner": settings.learner,
            "env_steps_per_s": float(steps_per_s),
            "of_baseline": float(ratio),
            "rounds": sizes.learner_rounds,
            "apprentice": learner == own,
        }
        for learner, settings, steps_per_s, ratio in zip(
            learners, all_settings, np.median(rates, axis=0), ratios, strict=True
        )
    ]
    for row in rows:
        log(
            f"bench learner {row['learner']}: {row['env_steps_per_s']:.0f} env steps/s, "
            f"{row['of_baseline']:.2f}x"
        )
    return rows


def bench_training(config: Config, sizes: BenchSizes, log: Log) -> dict[str, Any]:
    """The baseline learner's training (SB3 TD3 + HER) against its ceiling: env steps/s of training, the
    gradient step (``model.train``) and HER's ``sample`` alone in ms, and the plain-torch update of the
    same networks on random batches (:mod:`experts.ceiling`), all in this process."""
    settings = _learner_settings(config, *BASELINE_LEARNER)
    model, env, steps_per_s = _timed_training(settings, config, sizes.training_steps)
    assert model.replay_buffer is not None
    start = time.perf_counter()
    model.train(gradient_steps=sizes.gradient_steps, batch_size=settings.batch_size)
    step_ms = 1000 * (time.perf_counter() - start) / sizes.gradient_steps
    buffer = model.replay_buffer
    start = time.perf_counter()
    for _ in range(sizes.gradient_steps):
        buffer.sample(settings.batch_size, env=model._vec_normalize_env)
    sample_ms = 1000 * (time.perf_counter() - start) / sizes.gradient_steps
    env.close()
    spaces = env.observation_space.spaces.values()  # type: ignore[attr-defined]
    obs_dim = sum(int(np.prod(space.shape)) for space in spaces)
    act_dim = int(np.prod(env.action_space.shape or ()))
    plain_ms = plain_step_ms(settings, obs_dim, act_dim, sizes.gradient_steps)
    result = {
        "training_env_steps_per_s": steps_per_s,
        "gradient_step_ms": step_ms,
        "her_sample_ms": sample_ms,
        "plain_torch_step_ms": plain_ms,
        "step_of_ceiling": plain_ms / step_ms,
        "her_share_of_step": sample_ms / step_ms,
        "net_arch": list(settings.net_arch),
        "batch_size": settings.batch_size,
    }
    log(
        f"bench training: {steps_per_s:.0f} env steps/s; gradient step {step_ms:.2f} ms (HER sample "
        f"{sample_ms:.2f} ms), plain torch {plain_ms:.2f} ms: {plain_ms / step_ms:.2f} of the ceiling"
    )
    return result


#: The expert benchmark's bar: deterministic success on the check episodes.
EXPERT_BAR = 0.95


def bench_expert(config: Config, algo: str, sizes: BenchSizes, log: Log) -> dict[str, Any]:
    """Train with the expert stage's periodic check (its bar :data:`EXPERT_BAR`); the env steps and
    training seconds until the first check that meets it."""
    run = config.run
    expert = dataclasses.replace(
        config.expert,
        algo=algo,
        timesteps=sizes.expert_max_steps,
        check_every=sizes.expert_check_every,
        check_episodes=sizes.check_episodes,
        check_success=EXPERT_BAR,
    )
    config = dataclasses.replace(config, expert=expert)
    with (
        tempfile.TemporaryDirectory() as tmp,
        RolloutRunner(run.env_id, run.horizon, workers=config.compute.workers) as runner,
    ):
        _, metrics = train_expert(config, runner, Path(tmp) / "model.zip", progress_bar=False)
    curve = [
        {"steps": c["timesteps"], "train_s": c["train_s"], "success": c["score"]} for c in metrics["checks"]
    ]
    reached = next((c for c in curve if c["success"] >= EXPERT_BAR), None)
    outcome = f"at {reached['steps']} steps, {reached['train_s']:.1f} s" if reached else "not reached"
    log(f"bench expert {algo}: {EXPERT_BAR} {outcome} (at most {sizes.expert_max_steps} steps)")
    return {
        "algo": algo,
        "reached": reached is not None,
        "steps_to_095": reached and reached["steps"],
        "train_s_to_095": reached and reached["train_s"],
        "curve": curve,
    }


#: The IRL loop's baseline (every apprentice from scratch, full budget) and the run's own settings.
STRATEGIES: dict[str, list[str]] = {
    "from_scratch": ["apprentice.warm_start=false", "apprentice.stop_gap=0", "apprentice.reuse_episodes=0"],
    "project": [],
}


def strategy_label(config: Config) -> str:
    apprentice = config.apprentice
    parts = [
        name
        for name, used in (
            (f"{apprentice.reuse_episodes} random episodes reused", apprentice.reuse_episodes > 0),
            ("warm start", apprentice.warm_start),
            (f"early stop at gap {apprentice.stop_gap:g}", apprentice.stop_gap > 0),
        )
        if used
    ]
    return " + ".join(parts) or "from scratch"


def _strategy_run(source: RunPaths, target: Path, overrides: list[str]) -> tuple[Config, RunPaths]:
    """A copy of ``source`` up to what the learn stage needs, under its config with ``overrides``."""
    config, _ = load_run(source.root, None, [])
    for stage in needed(BY_NAME["learn"]):
        for path in stage.outputs(config, source):
            copy = target / path.relative_to(source.root)
            copy.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, copy)
    return prepare_run(target, source.config, overrides)


def _first_mixture_meeting_bar(
    cfg: Config, paths: RunPaths, method: str, history: HistoryRecord, sizes: BenchSizes
) -> dict[str, Any] | None:
    """The first k whose mixture of apprentices 1..k meets the bar, with the steps and seconds spent."""
    mu_expert = np.asarray(history.mu_expert)
    apprentices = history.apprentices
    seeds = episode_seeds(Stream.EVALUATION, cfg.run.seed, sizes.check_episodes)
    steps = wall = 0.0
    with RolloutRunner(cfg.run.env_id, cfg.run.horizon, workers=cfg.compute.workers) as runner:
        for k, it in enumerate(apprentices, start=1):
            steps += it.metrics["timesteps"]
            wall += it.metrics["train_wall_s"] + (it.metrics.get("mu_wall_s") or 0.0)
            mus = np.stack([a.mu for a in apprentices[:k]])
            mixture = fit_mixture(mu_expert, mus)
            lam, distance = mixture.lam, mixture.relative_distance
            if distance > QUALITY_DISTANCE:
                continue  # no need to roll the mixture out
            specs = [Saved(paths.apprentice_model(method, a.index)) for a in apprentices[:k]]
            rng = np.random.default_rng([cfg.run.seed, k])
            success = float(mixture_episodes(runner, specs, lam, seeds, rng).final_success.mean())
            if success >= QUALITY_SUCCESS:
                return {
                    "iteration": k,
                    "apprentice_env_steps": int(steps),
                    "wall_s": round(wall, 2),
                    "relative_distance": distance,
                    "success": success,
                }
    return None


def bench_irl(config: Config, paths: RunPaths, method: str, sizes: BenchSizes, log: Log) -> dict[str, Any]:
    """Apprentice env steps and seconds until the mixture meets the bar, per training strategy."""
    require(paths.expert_features, "features")
    results: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, overrides in STRATEGIES.items():
            cfg, run_paths = _strategy_run(paths, Path(tmp) / name, overrides)
            start = time.perf_counter()
            run_stage("learn", cfg, run_paths, True, lambda m: None, [method])
            loop_s = time.perf_counter() - start
            history = load_history(run_paths.history(method), method)
            met = _first_mixture_meeting_bar(cfg, run_paths, method, history, sizes)
            results[name] = {
                "bar_met": met,
                "iterations": len(history.apprentices),
                "stop_reason": history.stop_reason,
                "total_apprentice_env_steps": history.apprentice_env_steps,
                "total_wall_s": round(loop_s, 2),
            }
            log(
                f"bench irl {name}: bar met {met}, loop {history.stop_reason} after "
                f"{results[name]['iterations']} apprentice(s), {history.apprentice_env_steps} env steps, "
                f"{loop_s:.0f} s"
            )
    scratch, project = results["from_scratch"], results["project"]
    if scratch["bar_met"] and project["bar_met"]:
        results["ratio_env_steps_to_bar"] = (
            project["bar_met"]["apprentice_env_steps"] / scratch["bar_met"]["apprentice_env_steps"]
        )
        results["ratio_wall_to_bar"] = project["bar_met"]["wall_s"] / scratch["bar_met"]["wall_s"]
    results["ratio_total_env_steps"] = (
        project["total_apprentice_env_steps"] / scratch["total_apprentice_env_steps"]
    )
    results["ratio_total_wall"] = project["total_wall_s"] / scratch["total_wall_s"]
    return results


def bench_pipeline(config_file: Path, log: Log) -> dict[str, Any]:
    """The whole pipeline of ``config_file`` on a fresh run folder, in this process: its wall time and,
    per stage, the seconds and env steps its stamp recorded (the rest is imports and bookkeeping)."""
    with tempfile.TemporaryDirectory() as tmp:
        config, paths = prepare_run(Path(tmp) / "pipeline", config_file, [])
        start = time.perf_counter()
        run_pipeline(config, paths, False, lambda message: None)
        total_s = time.perf_counter() - start
        stages = {
            stamp: read_json(paths.stamp(stamp), "stage stamp", stamp)["cost"]
            for stamp in stage_status(config, paths, pipeline_only=True)
        }
    parts = [f"{name} {cost['wall_s']:.1f} s / {cost['env_steps']} steps" for name, cost in stages.items()]
    log(f"bench pipeline: {total_s:.1f} s; " + ", ".join(parts))
    return {"wall_s": round(total_s, 2), "stages": stages}


def run_bench(run_dir: Path, quick: bool, out: Path, log: Log) -> dict[str, Any]:
    """Run every benchmark, print the table and write it as JSON to ``out``.

    The full mode benchmarks the configuration of ``run_dir`` (whose features stage must be done);
    ``--quick`` builds a throw-away smoke run and tiny budgets, only to prove the benchmark works.
    """
    sizes = QUICK if quick else FULL
    with tempfile.TemporaryDirectory() as tmp:
        if quick:
            run_dir = Path(tmp) / "smoke"
            smoke = Path(__file__).resolve().parents[1] / "configs" / "smoke.toml"
            config, paths = prepare_run(run_dir, smoke, ["compute.workers=2"])
            for stage in ("expert", "demos", "features"):
                run_stage(stage, config, paths, False, log)
        else:
            config, paths = prepare_run(run_dir, None, [])
        require(paths.expert_features, "features")
        if not config.irl.methods:
            raise UserError(f"{run_dir} has no IRL method ([irl] methods = []); bench a run that has one")
        method = config.irl.methods[0]
        results = {
            "mode": "quick" if quick else "full",
            "run": str(run_dir),
            "method": method,
            "strategy": strategy_label(config),
            "rollouts": bench_rollouts(config, sizes, log),
            "training": bench_training(config, sizes, log),
            "learners": bench_learners(config, sizes, log),
            "expert": [bench_expert(config, algo, sizes, log) for algo in ("td3", "ddpg")],
            "irl": bench_irl(config, paths, method, sizes, log),
            "pipeline": bench_pipeline(paths.config, log),
        }
    write_json(out, results)
    print(format_table(results))
    log(f"bench: -> {out}")
    return results


def _fmt(value: Any, spec: str = ".2f") -> str:
    return "n/a" if value is None else format(value, spec)


def _ratio(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.2f}x"


Row = tuple[str, str, str, str]


def _rollout_rows(r: dict[str, Any]) -> list[Row]:
    return [
        (
            "rollouts (env steps/s)",
            f"{r['ceiling_steps_per_s']:.0f} raw env, random actions ({r['ceiling_processes']} processes)",
            f"{r['estimator_steps_per_s']:.0f} estimator ({r['workers']} workers)",
            f"{r['estimator_of_ceiling']:.2f} of it",
        ),
        (
            "rollouts (env steps/s)",
            f"{r['baseline_steps_per_s']:.0f} one-env loop ({r['baseline_of_ceiling']:.2f} of the raw env)",
            f"{r['estimator_steps_per_s']:.0f} estimator",
            f"{r['speedup']:.2f}x",
        ),
    ]


def _training_rows(t: dict[str, Any]) -> list[Row]:
    arch = f"net_arch {t['net_arch']}, batch {t['batch_size']}"
    return [
        ("training (env steps/s)", "", f"{t['training_env_steps_per_s']:.0f} TD3 + HER, {arch}", ""),
        (
            "training: one gradient step (ms)",
            f"{t['plain_torch_step_ms']:.2f} plain torch, same networks",
            f"{t['gradient_step_ms']:.2f} SB3 TD3 + HER",
            f"{t['step_of_ceiling']:.2f} of it",
        ),
        (
            "training: HER sampling (ms)",
            "",
            f"{t['her_sample_ms']:.2f} HerReplayBuffer.sample",
            f"{t['her_share_of_step']:.2f} of the step",
        ),
    ]


def _learner_rows(learners: list[dict[str, Any]]) -> list[Row]:
    baseline = learners[0]
    return [
        (
            "training: learner (env steps/s)" + (", the apprentice's" if row["apprentice"] else ""),
            f"{baseline['env_steps_per_s']:.0f} {baseline['learner']}",
            f"{row['env_steps_per_s']:.0f} {row['learner']}",
            f"{row['of_baseline']:.2f}x",
        )
        for row in learners[1:]
    ]


def _expert_rows(experts: list[dict[str, Any]]) -> list[Row]:
    return [
        (
            f"expert {e['algo']}: to success 0.95",
            "",
            f"{_fmt(e['steps_to_095'], 'd')} env steps, {_fmt(e['train_s_to_095'], '.1f')} s training",
            "",
        )
        for e in experts
    ]


def _irl_rows(irl: dict[str, Any], method: str, strategy: str) -> list[Row]:
    s, w = irl["from_scratch"], irl["project"]
    rows: list[Row] = []
    for label, key, unit in (("env steps", "apprentice_env_steps", "d"), ("wall s", "wall_s", ".1f")):
        rows.append(
            (
                f"IRL {method}: {label} to the bar",
                f"{_fmt(s['bar_met'] and s['bar_met'][key], unit)} from scratch",
                f"{_fmt(w['bar_met'] and w['bar_met'][key], unit)} {strategy}",
                _ratio(irl.get("ratio_wall_to_bar" if key == "wall_s" else "ratio_env_steps_to_bar")),
            )
        )
    rows.append(
        (
            f"IRL {method}: whole loop (env steps)",
            f"{s['total_apprentice_env_steps']} ({s['iterations']} it, {s['stop_reason']})",
            f"{w['total_apprentice_env_steps']} ({w['iterations']} it, {w['stop_reason']})",
            f"{irl['ratio_total_env_steps']:.2f}x",
        )
    )
    rows.append(
        (
            f"IRL {method}: whole loop (wall s)",
            f"{s['total_wall_s']:.1f}",
            f"{w['total_wall_s']:.1f}",
            f"{irl['ratio_total_wall']:.2f}x",
        )
    )
    return rows


def _pipeline_rows(pipeline: dict[str, Any]) -> list[Row]:
    rows: list[Row] = []
    for stage, cost in pipeline["stages"].items():
        share = cost["wall_s"] / pipeline["wall_s"]
        spent = f"{cost['wall_s']:.1f} s, {cost['env_steps']} env steps"
        rows.append((f"pipeline: {stage}", "", spent, f"{share:.0%}"))
    rows.append(("pipeline: all stages, one process", "", f"{pipeline['wall_s']:.1f} s", ""))
    return rows


def format_table(results: dict[str, Any]) -> str:
    """The benchmark's results as an aligned text table: measure, baseline, project, ratio."""
    rows = [
        *_rollout_rows(results["rollouts"]),
        *_training_rows(results["training"]),
        *_learner_rows(results["learners"]),
        *_expert_rows(results["expert"]),
        *_irl_rows(results["irl"], results["method"], results["strategy"]),
        *_pipeline_rows(results["pipeline"]),
    ]
    header = ("measure", "baseline", "project", "ratio")
    widths = [max(len(str(row[i])) for row in [header, *rows]) for i in range(4)]
    lines = [" | ".join(str(c).ljust(widths[i]) for i, c in enumerate(row)) for row in [header, *rows]]
    lines.insert(1, "-+-".join("-" * wd for wd in widths))
    return "\n".join(lines)
