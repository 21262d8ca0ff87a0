"""The grid axis of a sweep: config keys given several values; each combination is a cell of run folders.

``--grid demos.episodes=1,2,5`` makes three cells, ``runs/<name>/grid/demos.episodes=1/`` and so on, each
holding ``seeds/<seed>/`` like a sweep without a grid; several ``--grid`` flags make their product. A cell
is an ordinary experiment: its config is the sweep's with the cell's keys set.
"""

import itertools
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from common.errors import UserError
from irl.config import load_config, parse_value

#: What a grid value may contain: it names a folder.
_VALUE = re.compile(r"[A-Za-z0-9._+-]+")
#: Keys the grid may not vary: the seeds are the sweep's own axis.
_NOT_ON_GRID = {"run.seed": "give the seeds with --seeds"}


@dataclass(frozen=True)
class Cell:
    """One combination of grid values: ``name`` is its folder (``""`` for a sweep without a grid)."""

    values: tuple[tuple[str, str], ...]  # (key, value text), in the order of the --grid flags

    @property
    def name(self) -> str:
        return ",".join(f"{key}={value}" for key, value in self.values)

    @property
    def overrides(self) -> list[str]:
        return [f"{key}={value}" for key, value in self.values]

    def value(self, key: str) -> Any:
        """The cell's value of ``key`` as TOML reads it (a number stays a number)."""
        return parse_value(dict(self.values)[key])


def parse_grid(flags: Sequence[str]) -> dict[str, list[str]]:
    """``["demos.episodes=1,2,5"]`` -> ``{"demos.episodes": ["1", "2", "5"]}``; malformed flags are errors."""
    grid: dict[str, list[str]] = {}
    for flag in flags:
        key, sep, text = flag.partition("=")
        key = key.strip()
        if not sep or not re.fullmatch(r"[a-z_]+\.[a-z_]+", key):
            raise UserError(f"--grid {flag!r} must look like section.key=v1,v2, e.g. demos.episodes=1,2,5")
        if key in _NOT_ON_GRID:
            raise UserError(f"--grid {flag!r}: {key} cannot be a grid axis; {_NOT_ON_GRID[key]}")
        if key in grid:
            raise UserError(f"--grid {key} is given twice; give each key once with all its values")
        values = [value.strip() for value in text.split(",")]
        if not text.strip() or not all(values):
            raise UserError(f"--grid {flag!r} lists an empty value; give values like {key}=1,2,5")
        odd = next((v for v in values if not _VALUE.fullmatch(v)), None)
        if odd is not None:
            raise UserError(f"--grid {key}: value {odd!r} may hold only letters, digits and . _ + -")
        if len(set(values)) < len(values):
            raise UserError(f"--grid {flag!r} repeats a value")
        grid[key] = values
    return grid


def grid_cells(grid: dict[str, list[str]]) -> list[Cell]:
    """Every combination of the grid's values (one cell without a name when the grid is empty)."""
    keys = list(grid)
    return [Cell(tuple(zip(keys, combo, strict=True))) for combo in itertools.product(*grid.values())]


def check_cells(config_path: Path, overrides: Sequence[str], cells: list[Cell]) -> None:
    """Load every cell's config once, before any task: an unknown key or a value the key rejects is a
    one-line error naming the cell."""
    for cell in cells:
        try:
            load_config(config_path, [*overrides, *cell.overrides])
        except UserError as exc:
            raise UserError(f"--grid cell {cell.name or '(none)'}: {exc}") from None


def cell_dir(run_dir: Path, cell: Cell) -> Path:
    """The folder of one cell's seeds: the sweep's own folder without a grid."""
    return run_dir / "grid" / cell.name if cell.name else run_dir
