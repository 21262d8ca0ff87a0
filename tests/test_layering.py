"""The dependency direction of the design, from numpy up to the command line.

common, features (numpy) <- irl.maths (+ cvxpy, scipy) <- experts (+ SB3, sb3-contrib, torch, sbx and
JAX, the simulator, minari, imitation; never irl) <- irl.pipeline, irl.bench, irl.cli <- irl.report
(+ matplotlib, nowhere else); Ray only in irl.sweep.
"""

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import ROOT

STDLIB = set(sys.stdlib_module_names)
SIMULATOR = {"stable_baselines3", "sb3_contrib", "torch", "gymnasium", "panda_gym", "pybullet", "experts"}


def _imports(path: Path) -> set[str]:
    """Every module a file imports, at any depth (lazy imports count), as dotted names."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def _outside(names: set[str], allowed: set[str]) -> set[str]:
    """The names that are neither the standard library nor inside one of the ``allowed`` packages."""
    return {
        n
        for n in names
        if n.split(".")[0] not in STDLIB and not any(n == a or n.startswith(a + ".") for a in allowed)
    }


def _files(*parts: str) -> list[Path]:
    return sorted((ROOT.joinpath(*parts)).rglob("*.py"))


def _ids(path: Path) -> str:
    return str(path.relative_to(ROOT))


@pytest.mark.parametrize("path", _files("common") + _files("features"), ids=_ids)
def test_the_bottom_layers_use_numpy_only(path):
    assert _outside(_imports(path), {"numpy", "common", "features"}) == set()


@pytest.mark.parametrize("path", _files("irl", "maths"), ids=_ids)
def test_irl_maths_needs_only_numpy_cvxpy_and_features(path):
    assert _outside(_imports(path), {"numpy", "cvxpy", "scipy", "common", "features", "irl.maths"}) == set()


@pytest.mark.parametrize("path", _files("experts"), ids=_ids)
def test_the_simulator_layer_never_imports_irl(path):
    allowed = {
        "numpy",
        "common",
        "features",
        "experts",
        "torch",
        "stable_baselines3",
        "sb3_contrib",  # TQC, a learner for the agents a recovered reward trains
        "sbx",  # SB3's JAX port, imported inside experts/learners.py's functions
        "jax",
        "gymnasium",
        "tqdm",
        "minari",
        "imitation",  # the optional peers extra, imported inside functions (experts/adversarial.py)
    }
    assert _outside(_imports(path), allowed | {"panda_gym", "pybullet"}) == set()


@pytest.mark.parametrize("path", _files("irl"), ids=_ids)
def test_matplotlib_only_in_the_report_the_simulator_in_the_pipeline_ray_in_the_sweep(path):
    imported = {n.split(".")[0] for n in _imports(path)}
    if "report" not in path.relative_to(ROOT).parts:
        assert "matplotlib" not in imported
    if path.parent.name != "pipeline" and path.relative_to(ROOT) not in (
        Path("irl/bench.py"),
        Path("irl/sweep.py"),
    ):
        assert imported & SIMULATOR == set()
    if path.relative_to(ROOT) != Path("irl/sweep.py"):
        assert "ray" not in imported


def test_the_layering_check_sees_an_import_of_irl_in_experts(tmp_path):
    """The checks above are live: a file like experts/ that imports irl fails them."""
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from irl.config import Config\n    import numpy\n")
    assert _outside(_imports(bad), {"numpy", "experts"}) == {"irl.config"}


def _loaded_after(code: str) -> set[str]:
    """Top-level packages in sys.modules after running ``code`` in a fresh interpreter."""
    probe = code + "\nimport sys; print(' '.join(sorted({m.split('.')[0] for m in sys.modules})))"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, check=True)
    return set(done.stdout.split())


def test_the_simulator_layer_loads_neither_cvxpy_nor_irl():
    loaded = _loaded_after("import experts.envs, experts.rollouts, experts.training")
    assert {"cvxpy", "irl", "matplotlib"} & loaded == set()


def test_a_config_error_answers_before_torch_sb3_or_matplotlib_load(tmp_path):
    code = (
        "from irl.cli import main\n"
        f"assert main(['expert', '--config', {str(tmp_path / 'missing.toml')!r}, '--run-dir', "
        f"{str(tmp_path / 'run')!r}]) == 2"
    )
    loaded = _loaded_after(code)
    assert {"torch", "stable_baselines3", "matplotlib", "pybullet", "cvxpy"} & loaded == set()


def test_stages_that_only_read_files_load_no_simulator_and_no_solver():
    """features, task-only without a style and report start in a fraction of a second (issue 13)."""
    loaded = _loaded_after("import irl.pipeline.expert_features, irl.pipeline.task_only, irl.report.stage")
    assert {"torch", "stable_baselines3", "pybullet", "cvxpy"} & loaded == set()


@pytest.mark.parametrize("path", _files("irl", "pipeline"), ids=_ids)
def test_the_pipeline_layer_imports_neither_the_report_nor_the_layers_above(path):
    """The registry (irl.stages) and runner sit above both the pipeline and the report."""
    above = {"irl.report", "irl.stages", "irl.runner", "irl.cli", "irl.sweep", "irl.bench", "irl.generated"}
    assert {n for n in _imports(path) if any(n == a or n.startswith(a + ".") for a in above)} == set()


@pytest.mark.parametrize("path", _files("irl") + _files("experts") + _files("common"), ids=_ids)
def test_no_module_is_imported_by_a_string(path):
    """importlib would hide an import from the checks above."""
    assert "import_module" not in path.read_text(encoding="utf-8") and "__import__" not in path.read_text(
        encoding="utf-8"
    )


def _module_graph() -> dict[str, set[str]]:
    """The project's modules and those of the project each imports, at any depth (lazy imports count;
    imports only for type checking do not, since they never run)."""
    files = {
        ".".join(p.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__"): p
        for package in ("common", "features", "experts", "irl")
        for p in _files(package)
    }
    graph = {}
    for module, path in files.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        typing_only = {
            id(n)
            for block in ast.walk(tree)
            if isinstance(block, ast.If) and ast.unparse(block.test) == "TYPE_CHECKING"
            for n in ast.walk(block)
        }
        names = set()
        for node in ast.walk(tree):
            if id(node) in typing_only:
                continue
            if isinstance(node, ast.Import):
                names |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names |= {node.module} | {f"{node.module}.{a.name}" for a in node.names}
        graph[module] = {n for n in names if n in files and n != module}
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph`` (its modules in order), or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(module: str) -> list[str] | None:
        state[module] = 1
        path.append(module)
        for target in sorted(graph[module]):
            if state.get(target) == 1:
                return path[path.index(target) :] + [target]
            if target not in state and (found := visit(target)):
                return found
        state[module] = 2
        path.pop()
        return None

    return next((c for m in sorted(graph) if m not in state and (c := visit(m))), None)


def test_no_module_imports_itself_through_others():
    assert _cycle(_module_graph()) is None


def test_the_cycle_check_sees_a_cycle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]


@pytest.mark.parametrize("package", ["common", "features", "experts", "irl"])
def test_no_function_is_longer_than_60_lines(package):
    long = [
        f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({node.end_lineno - node.lineno + 1} lines)"
        for path in _files(package)
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8")))
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
        and node.end_lineno is not None
        and node.end_lineno - node.lineno + 1 > 60
    ]
    assert long == []
