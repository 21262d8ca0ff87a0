"""The finished iterations of one method's loop on disk: which may be resumed, and committing new ones.

Iteration ``i`` is built in a private staging folder (its apprentice model, then its JSON files) and
renamed onto ``irl/<method>/iter_NNN`` in one step, so a folder that exists is complete.
"""

import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from common.files import make_staging_dir, remove_leftovers, write_json, write_npz
from experts.episodes import Episodes
from irl.maths.iteration import Iteration
from irl.pipeline.freshness import ARTIFACT_LAYOUT, Digests, read_record
from irl.pipeline.history import commit_iteration, load_iterations
from irl.pipeline.rundir import APPRENTICE_MODEL, MU_EPISODES, RunPaths


@dataclass
class Pending:
    """An iteration in progress: its staging folder and what the steps produced for the commit."""

    folder: Path  # renamed onto iter_NNN when the iteration is committed
    mu_wall_s: float | None = None
    mu_episodes: Episodes | None = None


class IterationStore:
    """``irl/<method>/``: the iterations finished so far and those being built."""

    def __init__(self, paths: RunPaths, method: str) -> None:
        self.paths, self.method = paths, method
        self.pending: dict[int, Pending] = {}

    def resume(self, inputs: Digests, force: bool, k: int, log: Callable[[str], None]) -> list[Iteration]:
        """The finished iterations that may be reused: only those computed from identical inputs.

        An iteration depends on the learn parameters and on mu_E as much as on its predecessors, so the
        method folder records the digests of the stage's inputs (``params/learn.toml`` and
        ``expert_features.json``); any difference (or ``--force``) starts the method afresh. A damaged
        iteration (a file not as written) is redone with every one after it.
        """
        method_dir, record = self.paths.method_dir(self.method), self.paths.method_inputs(self.method)
        inputs = {**inputs, "layout": str(ARTIFACT_LAYOUT)}  # an older layout's iterations lack files
        if method_dir.exists() and (force or read_record(record) != inputs):
            shutil.rmtree(method_dir)
        method_dir.mkdir(parents=True, exist_ok=True)
        write_json(record, inputs)
        self.paths.history(self.method).unlink(missing_ok=True)  # stale until this run finishes
        remove_leftovers(method_dir)
        return load_iterations(method_dir, k, log)

    def staging(self, index: int) -> Pending:
        if index not in self.pending:
            self.pending[index] = Pending(make_staging_dir(self.paths.iteration_dir(self.method, index)))
        return self.pending[index]

    def staged_model(self, index: int) -> Path:
        """Where apprentice ``index``'s model waits until its iteration is committed."""
        return self.staging(index).folder / APPRENTICE_MODEL

    def model(self, index: int) -> Path:
        """The model of a committed apprentice."""
        return self.paths.apprentice_model(self.method, index)

    def commit(self, iteration: Iteration) -> None:
        """Write iteration ``i``'s files into its staging folder and rename it onto ``iter_NNN``."""
        pending = self.pending.pop(iteration.index)
        iteration.metrics["mu_wall_s"] = pending.mu_wall_s
        if pending.mu_episodes is not None:
            write_npz(pending.folder / MU_EPISODES, pending.mu_episodes.arrays())
        commit_iteration(pending.folder, self.paths.iteration_dir(self.method, iteration.index), iteration)
