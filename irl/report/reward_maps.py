"""Heat maps of a reward r = w . phi over the workspace: what a recovered w asks of the end-effector.

phi reads (achieved goal, desired goal) only, so for one goal the reward is a function of the
end-effector's position, drawn here on two planes through that goal: the side slice (x, z) at the goal's
y and the top slice (x, y) at the goal's height. Each column is one expert evaluation episode: its goal,
its path (projected onto the slice) and the style's zone or floor where the slice cuts them.
"""

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.patches import Circle

from features.maps import FeatureMap
from features.styles import GOAL_HIGH, GOAL_LOW, Style
from irl.report.figures import new_figure, save_figure

#: The drawn workspace: the goal box and a margin around it (metres).
MARGIN = 0.05
#: Points per axis of each slice.
RESOLUTION = 90
#: Expert episodes (columns) per figure.
GOALS_SHOWN = 3
#: The two slices: (horizontal axis, vertical axis, the axis held at the goal's value, title).
SLICES = ((0, 2, 1, "side slice"), (0, 1, 2, "top slice"))


def reward_on_slice(
    feature_map: FeatureMap, w: np.ndarray, goal: np.ndarray, axes: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u, v, r): the grid of the slice through ``goal`` spanned by ``axes`` and (w / ||w||) . phi on it,
    r of shape (len(v), len(u))."""
    a, b = axes
    low, high = GOAL_LOW - MARGIN, GOAL_HIGH + MARGIN
    u = np.linspace(low[a], high[a], RESOLUTION)
    v = np.linspace(low[b], high[b], RESOLUTION)
    points = np.broadcast_to(np.asarray(goal, dtype=np.float64), (RESOLUTION, RESOLUTION, 3)).copy()
    points[..., a], points[..., b] = np.meshgrid(u, v)
    w = np.asarray(w, dtype=np.float64)
    return u, v, feature_map(points, np.broadcast_to(goal, points.shape)) @ (w / np.linalg.norm(w))


def shown_episodes(goals: np.ndarray, style: Style, count: int = GOALS_SHOWN) -> list[int]:
    """The expert episodes whose goals the figure slices through: with a keep-out zone the ones whose
    slices pass nearest its centre (both cut it where they can: that is where the style shows), else the
    first ones."""
    if style.name == "avoid":
        centre = np.asarray(style.geometry.zone_center)
        held = [axis for _, _, axis, _ in SLICES]
        off_plane = np.abs(goals[:, held] - centre[held])
        order = np.argsort(off_plane.max(axis=1), kind="stable")
        return sorted(int(i) for i in order[:count])
    return list(range(min(count, len(goals))))


def _draw_style_on_slice(ax: Any, style: Style, goal: np.ndarray, slice_: tuple[int, int, int]) -> None:
    """The zone's cross-section by the slice's plane, or (side slice) the top-down approach's floor."""
    g = style.geometry
    a, b, held = slice_
    if style.name == "avoid":
        centre = np.asarray(g.zone_center)
        offset = abs(goal[held] - centre[held])
        if offset < g.zone_radius:
            radius = float(np.sqrt(g.zone_radius**2 - offset**2))
            ax.add_patch(Circle((centre[a], centre[b]), radius, fill=False, color="red", lw=1.5))
    elif style.name == "above" and b == 2:
        floor = goal[2] + g.above_margin
        for side in (-1, 1):
            edge = goal[a] + side * g.above_radius
            ax.plot([edge, edge + side * 0.3], [floor, floor], color="red", ls="--", lw=1.2)


def plot_reward_map(
    feature_map: FeatureMap,
    w: np.ndarray,
    title: str,
    expert_paths: tuple[np.ndarray, np.ndarray],
    style: Style,
    path: Path,
) -> None:
    """One reward's heat maps: a column per shown expert episode, the side and top slices through its
    goal, with its path on top. ``expert_paths`` are the expert's achieved goals (E, T + 1, 3) and goals
    (E, 3). One colour scale for the whole figure, so the columns compare."""
    achieved, goals = expert_paths
    shown = shown_episodes(goals, style)
    maps = {(e, s): reward_on_slice(feature_map, w, goals[e], s[:2]) for e in shown for s in SLICES}
    low = min(float(r.min()) for _, _, r in maps.values())
    high = max(float(r.max()) for _, _, r in maps.values())
    fig, axes = new_figure(2, len(shown), figsize=(4.8 * len(shown), 8), squeeze=False)
    fig.subplots_adjust(wspace=0.35)
    image = None
    for col, e in enumerate(shown):
        for row, slice_ in enumerate(SLICES):
            a, b, _, label = slice_
            u, v, r = maps[e, slice_]
            ax = axes[row][col]
            image = ax.pcolormesh(u, v, r, shading="auto", cmap="viridis", vmin=low, vmax=high)
            ax.plot(achieved[e, :, a], achieved[e, :, b], color="white", marker=".", ms=3, lw=1)
            ax.plot(*achieved[e, 0, [a, b]], "o", color="white", mfc="none")
            ax.plot(*goals[e, [a, b]], "*", color="orange", ms=14, mec="black")
            if style.active:
                _draw_style_on_slice(ax, style, goals[e], slice_[:3])
            goal = ", ".join(f"{c:.2f}" for c in goals[e])
            if row == 0:
                ax.set_title(f"episode {e}, goal ({goal})", fontsize="medium")
            ax.set(
                xlabel="xyz"[a] + " (m)",
                ylabel=f"{label}: " + "xyz"[b] + " (m)",
                aspect="equal",
            )
    fig.colorbar(image, ax=axes, shrink=0.6, label="r = (w / ||w||) . phi")
    drawn = {"avoid": "; red = the zone where the slice cuts it", "above": "; dashed = the approach floor"}
    fig.suptitle(
        f"{title}\nslices through each goal; white: the expert's path, o start, * goal"
        f"{drawn.get(style.name, '')}"
    )
    save_figure(fig, path)
