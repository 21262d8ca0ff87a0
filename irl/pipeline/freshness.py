"""When a finished stage may be skipped: by the content of what it was computed from, never by mtimes.

The stage registry (:mod:`irl.stages`) says what each stage reads and writes; after a stage succeeds, the
runner writes its stamp, ``stamps/<stage>.json``: the SHA-256 of every input it read
(its parameter file and the upstream artifacts) and of every output it wrote. It is up to date while
its outputs exist and both sets of digests still match. A timestamp can lie (a copied run folder, a
file restored from a backup, a stage rerun that wrote the same bytes); a digest cannot.
"""

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from common.errors import UserError
from common.files import file_digest, read_json, write_json
from experts.envs import env_steps as steps_taken
from irl.pipeline.rundir import RunPaths

Log = Callable[[str], None]
Digests = dict[str, str | None]

#: The layout of the artifacts the stages write. A stamp of another layout (older code) is stale, so a
#: run folder made before a change of layout is redone instead of failing on its files.
ARTIFACT_LAYOUT = 3  # 2: typed records with schema_version; 3: every iteration keeps its mu episodes


@dataclass(frozen=True)
class StageFiles:
    """What a stage reads and writes."""

    inputs: tuple[Path, ...]
    outputs: tuple[Path, ...]


def digests(files: tuple[Path, ...], root: Path) -> Digests:
    """SHA-256 of each file (None where missing), keyed by its path inside the run folder, or by its
    absolute path for one outside it (an imported dataset). A folder stands for every file it holds
    (see :func:`folder_files`), listed when the digests are taken: a file deleted since is a key fewer."""
    found: Digests = {}
    for path in files:
        for file in folder_files(path) if path.is_dir() else (path,):
            found[_key(file, root)] = file_digest(file)
    return found


def folder_files(folder: Path) -> list[Path]:
    """Every file below ``folder``, but those of temporary (dot-named) files and folders, in order."""
    return sorted(
        p
        for p in folder.rglob("*")
        if p.is_file() and not any(part.startswith(".") for part in p.relative_to(folder).parts)
    )


def _key(path: Path, root: Path) -> str:
    return str(path.relative_to(root)) if path.is_relative_to(root) else str(path.resolve())


def read_record(path: Path) -> Any:
    """A digest record as written, or None when it is missing or damaged (the work is then redone)."""
    if not path.is_file():
        return None
    try:
        return read_json(path, "digest record", "pipeline")
    except UserError:
        return None


class StageStamp:
    """The freshness record of one stage: check it before running, record it after success.

    Input digests are taken when the stamp is made, before the stage reads its inputs, so an input that
    changes while the stage runs leaves the stage stale rather than wrongly fresh.
    """

    def __init__(self, stage: str, files: StageFiles, paths: RunPaths) -> None:
        self.stage, self.paths, self.files = stage, paths, files
        self.inputs = digests(self.files.inputs, paths.root)
        self._started, self._steps_before = time.perf_counter(), steps_taken()

    def state(self) -> str:
        """The stage's state: missing, up to date, or stale (inputs, outputs or the layout changed)."""
        if not all(p.exists() for p in self.files.outputs):
            return "missing"
        current = {"inputs": self.inputs, "outputs": digests(self.files.outputs, self.paths.root)}
        recorded = read_record(self.paths.stamp(self.stage)) or {}
        if recorded and recorded.get("layout") != ARTIFACT_LAYOUT:
            return "stale (written by an older layout of the artifacts)"
        fresh = all(recorded.get(key) == value for key, value in current.items())
        return "up to date" if fresh else "stale (inputs or outputs changed)"

    def say_up_to_date(self, log: Log) -> None:
        log(f"{self.stage}: up to date ({self.files.outputs[0]}); use --force to rerun")

    def record(self, env_steps: int | None = None, learner: str | None = None) -> None:
        """Mark the stage finished from the inputs seen at the start and the outputs now on disk, with
        the seconds and env steps it took since the stamp was made (``irl bench`` reads them) and the
        learner that trained its agents, if any; work done in other processes gives its own count of
        ``env_steps``."""
        outputs = digests(self.files.outputs, self.paths.root)
        cost = {
            "wall_s": round(time.perf_counter() - self._started, 3),
            "env_steps": (steps_taken() - self._steps_before) if env_steps is None else env_steps,
        }
        record = {"layout": ARTIFACT_LAYOUT, "inputs": self.inputs, "outputs": outputs, "cost": cost}
        if learner is not None:
            record["learner"] = learner
        write_json(self.paths.stamp(self.stage), record)
