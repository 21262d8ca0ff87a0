"""The features stage: the expert's discounted feature expectations mu_E from the demonstrations."""

import numpy as np

from common.files import write_json
from experts.demos import load_demos
from features import estimate_feature_expectations
from irl.pipeline.job import StageJob
from irl.pipeline.wiring import feature_map_of, features_of


def run_features(job: StageJob) -> None:
    """mu_E, its standard error and noise floor into ``expert_features.json``."""
    config, paths, log = job.config, job.paths, job.log
    feature_map = feature_map_of(config)
    episodes = load_demos(paths.demos, env_id=config.run.env_id, horizon=config.run.horizon)
    estimate = estimate_feature_expectations(features_of(episodes, feature_map), config.features.gamma)
    write_json(
        paths.expert_features,
        {
            "mu": estimate.mu.tolist(),
            "stderr": estimate.stderr.tolist(),
            "noise_floor": estimate.noise_floor,
            "gamma": config.features.gamma,
            "horizon": config.run.horizon,
            "episodes": estimate.episodes,
            "feature_map": feature_map.name,
            "components": list(feature_map.component_names),
        },
    )
    log(f"features: mu_E = {np.round(estimate.mu, 4).tolist()} (noise floor {estimate.noise_floor:.4f})")
