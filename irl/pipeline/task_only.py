"""The task-only stage: in a style run, an agent trained by the apprentices' learner on the true sparse
task reward alone, so the report can show that the style is not what reaching does by itself."""

import time

from common.files import write_json
from experts.seeding import Stream
from irl.pipeline.job import StageJob
from irl.pipeline.wiring import agent_settings, env_settings


def run_task_only(job: StageJob) -> None:
    """Train the [apprentice] learner with HER (its from-scratch budget, no early stop) on the env's own
    reward, on the run's goals. Without a style the expert is that agent: the stage only
    records so in ``task_only/metrics.json``."""
    config, paths, log = job.config, job.paths, job.log
    if not config.run_style.active:
        paths.task_only_model.unlink(missing_ok=True)
        write_json(
            paths.task_only_metrics, {"trained": False, "why": "no style: the expert is the task-only agent"}
        )
        log("task-only: no style, so the expert itself is the task-only agent; nothing to train")
        return
    from experts.training import save_model, train  # the simulator, only where there is training to do

    run, settings = config.run, agent_settings(config.apprentice, config.features.gamma)
    log(f"task-only: training {settings.learner} on the task reward ({settings.timesteps} steps)")
    start = time.perf_counter()
    model, metrics = train(settings, env_settings(config, Stream.TASK_ONLY_TRAIN, run.seed))
    save_model(model, paths.task_only_model)
    write_json(
        paths.task_only_metrics,
        {"trained": True, **metrics, "seed": run.seed, "wall_s": round(time.perf_counter() - start, 3)},
    )
    log(f"task-only: trained in {metrics['train_wall_s']:.0f} s -> {paths.task_only_model}")
