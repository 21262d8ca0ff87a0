"""Work the IRL methods of one run share: ``irl/shared/<digest of the learn inputs>/``.

Every method starts from the random policy's mu^(0), and max-margin and projection both reach
w = mu_E - mu^(0) first, so their first apprentice is the same training run. Each piece of such work is
a folder named by the digest of everything it depends on; whoever finishes it first publishes it, and
the others copy it.
"""

import shutil
from pathlib import Path
from typing import Any

import numpy as np

from common.files import content_key, staged_folder, write_npz
from irl.pipeline.freshness import ARTIFACT_LAYOUT, Digests


class SharedWork:
    """The shared folder of one set of learn inputs; folders of other inputs are stale and removed."""

    def __init__(self, irl_dir: Path, inputs: Digests, force: bool) -> None:
        name = content_key({**inputs, "layout": str(ARTIFACT_LAYOUT)})[:16]  # another layout's work is stale
        base = irl_dir / "shared"
        for stale in base.glob("*"):
            if stale.is_dir() and (force or stale.name != name) and not stale.name.startswith("."):
                shutil.rmtree(stale, ignore_errors=True)  # --force redoes the shared work too
        self.root = base / name

    def entry(self, kind: str, **key: Any) -> Path:
        """The folder of one piece of shared work, named by the digest of everything it depends on."""
        return self.root / f"{kind}-{content_key({'kind': kind, **key})[:24]}"

    @staticmethod
    def publish(
        entry: Path,
        texts: dict[str, str],
        files: dict[str, Path] | None = None,
        arrays: dict[str, dict[str, np.ndarray]] | None = None,
    ) -> None:
        """Write an entry whole; when another method got there first (the same work), keep theirs."""
        with staged_folder(entry, keep_existing=True) as staging:
            for name, text in texts.items():
                (staging / name).write_text(text, encoding="utf-8")
            for name, source in (files or {}).items():
                shutil.copyfile(source, staging / name)
            for name, content in (arrays or {}).items():
                write_npz(staging / name, content)
