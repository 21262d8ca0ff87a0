"""The dependency direction of the design: features <- irl maths; SB3 and the simulator only in experts."""

import ast
from pathlib import Path

import pytest

from tests.conftest import ROOT

HEAVY = {"stable_baselines3", "torch", "gymnasium", "panda_gym", "pybullet", "experts"}
# The composition root may import experts, lazily.
COMPOSITION = {"cli.py", "stages.py", "scoring.py", "bench.py"}


def _top_level_imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("path", sorted((ROOT / "features").glob("*.py")), ids=lambda p: p.name)
def test_features_use_numpy_only(path):
    assert _top_level_imports(path) - {"numpy", "features", "collections", "dataclasses"} == set()


@pytest.mark.parametrize("path", sorted((ROOT / "irl").glob("*.py")), ids=lambda p: p.name)
def test_irl_maths_never_touches_sb3_or_the_simulator(path):
    if path.name in COMPOSITION:
        pytest.skip("composition root")
    assert _top_level_imports(path) & HEAVY == set()
