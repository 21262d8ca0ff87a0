"""The bc stage: the behaviour-cloning baseline, fitted on the same demonstrations the IRL loop reads."""

import dataclasses

from common.files import write_json, write_npz
from experts.demos import load_demos
from irl.pipeline.job import StageJob


def run_bc(job: StageJob) -> None:
    """Fit the [bc] MLP from (observation, desired goal) to the expert's actions -> ``bc/``."""
    config, paths, log = job.config, job.paths, job.log
    from experts.bc import BCSettings, fit_bc  # torch, only where there is fitting to do

    cfg = config.bc
    demos = load_demos(paths.demos, env_id=config.run.env_id, horizon=config.run.horizon)
    settings = BCSettings(**{**dataclasses.asdict(cfg), "net_arch": tuple(cfg.net_arch)})  # [bc] as is
    log(f"bc: fitting an MLP {list(settings.net_arch)} on {len(demos)} demonstrations")
    arrays, record = fit_bc(demos, settings)
    write_npz(paths.bc_policy, arrays)
    write_json(paths.bc_metrics, {**record, "demo_episodes": len(demos), "seed": cfg.seed})
    if record["val_loss"] is None:
        kept = f"nothing held out of {len(demos)} episodes: the last epoch kept"
    else:
        kept = f"best {record['best_epoch']}, validation loss {record['val_loss']:.4f}"
    log(f"bc: {record['epochs']} epochs ({kept}), {record['wall_s']:.1f} s -> {paths.bc_policy}")
