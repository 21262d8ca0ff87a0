"""Iteration folders and ``history.json`` of an IRL run: writing them and reading them back checked."""

import json
import re
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from common.errors import UserError
from common.files import file_digest, publish_folder, read_json, write_json
from common.records import read_record_file
from irl.maths.iteration import Iteration, mean_unit_weights
from irl.pipeline.schemas import HistoryRecord

ITERATION_DIR = re.compile(r"iter_(\d{3})")
#: Each iteration folder's list of its files and their SHA-256, written last before the folder is
#: published: a file changed, emptied or deleted since marks the iteration damaged, and it is redone.
MANIFEST = "files.json"


def iteration_to_json(iteration: Iteration) -> dict[str, Any]:
    return {
        "index": iteration.index,
        "w": None if iteration.w is None else iteration.w.tolist(),
        "t": iteration.t,
        "mu": iteration.mu.tolist(),
        "mu_stderr": iteration.mu_stderr.tolist(),
        "metrics": iteration.metrics,
    }


def commit_iteration(staging: Path, final: Path, iteration: Iteration) -> None:
    """Write the iteration's JSON into ``staging`` (which may already hold its model) and rename it."""
    record = iteration_to_json(iteration)
    write_json(staging / "w.json", {"w": record["w"], "t": record["t"]})
    write_json(staging / "mu.json", {"mu": record["mu"], "mu_stderr": record["mu_stderr"]})
    write_json(staging / "metrics.json", record["metrics"])
    files = sorted(p.name for p in staging.iterdir() if p.is_file())
    write_json(staging / MANIFEST, {name: file_digest(staging / name) for name in files})
    publish_folder(staging, final)


def load_iterations(method_dir: Path, k: int, log: Callable[[str], None]) -> list[Iteration]:
    """Finished iterations 0, 1, ... of an interrupted run, up to the first gap or damaged iteration
    (a file of it changed, emptied or deleted since it was written). Folders from there on are removed:
    the iterations they hold will be redone."""
    found = sorted(
        int(m.group(1)) for p in method_dir.glob("iter_*") if (m := ITERATION_DIR.fullmatch(p.name))
    )
    iterations: list[Iteration] = []
    for index in found:
        folder = method_dir / f"iter_{index:03d}"
        damage = None if index != len(iterations) else damaged_file(folder)
        if damage is not None:
            log(f"{damage} is missing or not as written; redoing the loop from iteration {index}")
        if index != len(iterations) or damage is not None:
            shutil.rmtree(folder)
            continue
        iterations.append(_load_iteration(folder, index, k))
    return iterations


def damaged_file(folder: Path) -> Path | None:
    """The first file of an iteration folder that is not as its manifest recorded (the manifest itself
    where it is missing or unreadable, as in a folder of an older layout); None when it is whole."""
    manifest = folder / MANIFEST
    try:
        recorded = json.loads(manifest.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return manifest
    if not isinstance(recorded, dict):
        return manifest
    for name, digest in recorded.items():
        if file_digest(folder / name) != digest:
            return folder / name
    return None


def _vector(value: Any, k: int, where: str) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64) if isinstance(value, list) else np.zeros(0)
    if array.shape != (k,) or not np.all(np.isfinite(array)):
        raise UserError(f"{where} must hold {k} finite numbers; delete that folder or rerun with --force")
    return array


def _load_iteration(folder: Path, index: int, k: int) -> Iteration:
    try:
        w_json = read_json(folder / "w.json", "iteration weights", "learn")
        mu_json = read_json(folder / "mu.json", "iteration feature expectations", "learn")
        metrics = read_json(folder / "metrics.json", "iteration metrics", "learn")
        w = None if index == 0 else _vector(w_json.get("w"), k, f"{folder / 'w.json'}: w")
        t = None if index == 0 else float(w_json["t"])
        mu = _vector(mu_json.get("mu"), k, f"{folder / 'mu.json'}: mu")
        stderr = _vector(mu_json.get("mu_stderr"), k, f"{folder / 'mu.json'}: mu_stderr")
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise UserError(
            f"iteration folder {folder} is malformed ({exc}); rerun `irl learn --force`"
        ) from None
    return Iteration(index=index, w=w, t=t, mu=mu, mu_stderr=stderr, metrics=metrics)


def load_history(path: Path, method: str) -> HistoryRecord:
    """Read ``history.json`` and check it belongs to ``method`` with iterations in order."""
    history = read_record_file(HistoryRecord, path, "IRL history", f"learn --method {method}")
    if history.method != method:
        raise UserError(f"{path} is the history of {history.method!r}, expected {method!r}; rerun learn")
    if [it.index for it in history.iterations] != list(range(len(history.iterations))):
        raise UserError(f"{path}: iterations are not numbered 0, 1, 2, ...; rerun `irl learn --force`")
    return history


def transfer_weights(history: HistoryRecord, rule: str) -> tuple[list[int], np.ndarray]:
    """(the apprentices whose w it comes from, w) by ``rule``: "mean", "largest-lambda" or "last"."""
    trained = {it.index: np.asarray(it.w, dtype=np.float64) for it in history.apprentices}
    if rule == "mean":
        return list(trained), mean_unit_weights(np.stack(list(trained.values())))
    if rule == "last":
        index = max(trained)
    else:
        mixture = history.mixture
        weights = dict(zip(mixture.indices, np.round(mixture.lam, 9), strict=True))
        index = max(weights, key=lambda i: (weights[i], i))
    return [index], trained[index]
