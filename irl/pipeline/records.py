"""Reading earlier stages' artifacts back, checked against the run's config."""

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from common.errors import UserError
from common.files import read_json
from common.records import read_record_file
from irl.config import Config
from irl.pipeline.rundir import RunPaths
from irl.pipeline.schemas import EvaluationRecord, ExpertMetrics, PeerResults, TransferResults
from irl.pipeline.wiring import feature_map_of

if TYPE_CHECKING:
    from experts.policies import PolicySpec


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


def load_evaluation(path: Path) -> EvaluationRecord:
    evaluation = read_record_file(EvaluationRecord, path, "evaluation", "evaluate")
    if "expert" not in evaluation.policies:
        raise UserError(f"{path} is not an evaluation file; rerun `irl evaluate --force`")
    return evaluation


def load_expert_metrics(paths: RunPaths) -> ExpertMetrics:
    return read_record_file(ExpertMetrics, paths.expert_metrics, "expert metrics", "expert")


def load_transfer_results(paths: RunPaths) -> TransferResults | None:
    """``transfer/results.json`` once ``irl transfer`` has run, else None."""
    if not paths.transfer_results.is_file():
        return None
    return read_record_file(TransferResults, paths.transfer_results, "transfer results", "transfer")


def load_peer_results(paths: RunPaths) -> PeerResults | None:
    """``peers/results.json`` once ``irl peers`` has run, else None."""
    if not paths.peers_results.is_file():
        return None
    return read_record_file(PeerResults, paths.peers_results, "peer results", "peers")


def expert_policy(config: Config, paths: RunPaths) -> "PolicySpec":
    """The expert as a policy spec: the scripted controller (with the run's style) or the SB3 model."""
    from experts.policies import Saved, Scripted

    if load_expert_metrics(paths).algo == "scripted":
        return Scripted(config.expert.scripted_gain, config.run_style)
    return Saved(paths.expert_model)
