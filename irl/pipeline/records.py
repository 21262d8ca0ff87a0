"""Reading earlier stages' artifacts back, checked against the run's config."""

from pathlib import Path
from typing import Any

import numpy as np

from common.errors import UserError
from common.files import read_json
from irl.config import Config
from irl.pipeline.rundir import RunPaths
from irl.pipeline.wiring import feature_map_of


def require(path: Path, stage: str) -> None:
    """Raise a one-line error naming the stage that makes ``path`` when it does not exist."""
    if not path.exists():
        raise UserError(f"{path} does not exist; run `irl {stage}` first")


def load_expert_features(config: Config, paths: RunPaths) -> dict[str, Any]:
    """``expert_features.json``, checked against the run's feature map, gamma and horizon."""
    data = read_json(paths.expert_features, "expert feature expectations", "features")
    fix = "rerun `irl features --force`"
    expected = {
        "feature_map": config.features.map,
        "gamma": config.features.gamma,
        "horizon": config.run.horizon,
    }
    for key, value in expected.items():
        if data.get(key) != value:
            raise UserError(
                f"{paths.expert_features} has {key} = {data.get(key)!r} but the config says {value!r}; {fix}"
            )
    k = feature_map_of(config).dim
    for key in ("mu", "stderr"):
        values = np.asarray(data.get(key, []), dtype=np.float64)
        if values.shape != (k,) or not np.all(np.isfinite(values)):
            raise UserError(f"{paths.expert_features}: {key} must hold {k} finite numbers; {fix}")
    return data


def load_evaluation(path: Path) -> dict[str, Any]:
    data = read_json(path, "evaluation", "evaluate")
    if not isinstance(data, dict) or "policies" not in data or "expert" not in data["policies"]:
        raise UserError(f"{path} is not an evaluation file; rerun `irl evaluate --force`")
    return data
