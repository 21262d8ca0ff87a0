"""The report's figures, drawn with matplotlib's object API (no GUI backend, no global state)."""

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle
from matplotlib.ticker import MaxNLocator

from common.files import atomic_path
from features.styles import Style
from irl.pipeline.schemas import EvaluationRecord, HistoryRecord


def new_figure(nrows: int = 1, ncols: int = 1, figsize: tuple[float, float] = (6, 4), **kwargs: Any) -> Any:
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(nrows, ncols, **kwargs)


def save_figure(fig: Any, path: Path) -> None:
    with atomic_path(path) as tmp, open(tmp, "wb") as handle:
        fig.savefig(handle, format="png", dpi=110, bbox_inches="tight")


def integer_iterations_and_legend(*axes: Any, fontsize: str | None = None) -> None:
    """What every per-iteration panel ends with: whole-number iterations on x, and its legend."""
    for ax in axes:
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.legend(fontsize=fontsize)


def plot_margins(histories: dict[str, HistoryRecord], path: Path) -> None:
    fig, ax = new_figure(figsize=(6, 4))
    for method, h in histories.items():
        its = [it for it in h.iterations if it.t is not None]
        xs = [it.index for it in its] + [len(h.iterations)]
        ax.plot(xs, [it.t for it in its] + [h.final_t], marker="o", label=method)
    any_h = next(iter(histories.values()))
    ax.axhline(any_h.noise_floor, color="grey", ls="--", label="noise floor of mu_E (||stderr||)")
    ax.axhline(any_h.epsilon, color="black", ls=":", label="epsilon")
    if any_h.stop_threshold > any_h.epsilon:
        ax.axhline(any_h.stop_threshold, color="black", ls="-.", label="stop: mu_E's noise along w")
    ax.set(xlabel="iteration i", ylabel="margin t^(i)", title="Margin t per iteration", yscale="log")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.legend()
    save_figure(fig, path)


def plot_distance_and_success(
    histories: dict[str, HistoryRecord], evaluation: EvaluationRecord, path: Path
) -> None:
    fig, (left, right) = new_figure(1, 2, figsize=(11, 4))
    for method, h in histories.items():
        its = h.iterations
        left.plot([it.index for it in its], [it.distance_to_expert for it in its], marker="o", label=method)
        apprentices = [it.index for it in its[1:]]
        success = [evaluation.policies[f"{method}/apprentice_{i}"].success_rate for i in apprentices]
        right.plot(apprentices, success, marker="o", label=method)
    right.axhline(evaluation.policies["expert"].success_rate, color="green", ls="--", label="expert")
    left.set(
        xlabel="iteration i (0 = random)",
        ylabel="||mu^(i) - mu_E||_2",
        title="Feature-expectation distance per iteration",
    )
    right.set(
        xlabel="iteration i",
        ylabel="true success rate",
        ylim=(-0.05, 1.05),
        title="True success of each apprentice",
    )
    integer_iterations_and_legend(left, right)
    save_figure(fig, path)


def plot_style_per_iteration(
    histories: dict[str, HistoryRecord], evaluation: EvaluationRecord, path: Path
) -> None:
    """Per iteration, each apprentice's style violation rate (with its CI) and true success."""
    fig, (left, right) = new_figure(1, 2, figsize=(11, 4))
    policies = evaluation.policies
    for method, h in histories.items():
        indices = [it.index for it in h.iterations[1:]]
        kept = [policies[f"{method}/apprentice_{i}"].style for i in indices]
        rates = np.array([k.violation_rate for k in kept if k is not None])
        bounds = np.array([k.violation_ci95 for k in kept if k is not None]).reshape(-1, 2)
        left.errorbar(
            indices,
            rates,
            yerr=np.clip([rates - bounds[:, 0], bounds[:, 1] - rates], 0.0, None),  # rounding can dip below 0
            marker="o",
            capsize=3,
            label=method,
        )
        success = [policies[f"{method}/apprentice_{i}"].success_rate for i in indices]
        right.plot(indices, success, marker="o", label=method)
    for name, colour in (("task-only", "red"), ("expert", "green")):
        left.axhline(policies[name].violation_rate or 0.0, color=colour, ls="--", label=name)
        right.axhline(policies[name].success_rate, color=colour, ls="--", label=name)
    left.set(
        xlabel="iteration i",
        ylabel="violation rate",
        ylim=(-0.05, 1.05),
        title="Style violations of each apprentice",
    )
    right.set(
        xlabel="iteration i",
        ylabel="true success rate",
        ylim=(-0.05, 1.05),
        title="True success of each apprentice",
    )
    integer_iterations_and_legend(left, right, fontsize="small")
    save_figure(fig, path)


def plot_reward_vs_true(histories: dict[str, HistoryRecord], path: Path) -> None:
    """Per iteration, the learned w against the true w*: cosine similarity and EPIC distance."""
    fig, (left, right) = new_figure(1, 2, figsize=(11, 4))
    for method, h in histories.items():
        versus = {it.index: it.reward_vs_true for it in h.iterations if it.reward_vs_true is not None}
        left.plot(list(versus), [v["cosine"] for v in versus.values()], marker="o", label=method)
        right.plot(list(versus), [v["epic"] for v in versus.values()], marker="o", label=method)
    left.set(xlabel="iteration i", ylabel="cos(w, w*)", ylim=(-1.05, 1.05), title="Cosine of w^(i) and w*")
    right.set(
        xlabel="iteration i", ylabel="EPIC distance", ylim=(-0.02, 1.0), title="EPIC(w^(i) . phi, w* . phi)"
    )
    integer_iterations_and_legend(left, right, fontsize="small")
    save_figure(fig, path)


def plot_weights(histories: dict[str, HistoryRecord], path: Path) -> None:
    fig, axes = new_figure(1, len(histories), figsize=(6 * len(histories), 4), squeeze=False)
    for ax, (method, h) in zip(axes[0], histories.items(), strict=True):
        its = h.apprentices  # every one has a w
        names, width = h.components, 0.8 / max(1, len(its))
        for j, it in enumerate(its):
            w = np.asarray(it.w) / np.linalg.norm(np.asarray(it.w))
            ax.bar(np.arange(len(names)) + j * width, w, width, label=f"w^({it.index})")
        ax.set_xticks(np.arange(len(names)) + width * (len(its) - 1) / 2, names)
        ax.axhline(0, color="black", lw=0.5)
        ax.set(title=f"{method}: learned w per iteration (unit norm)", ylabel="weight")
        ax.legend(fontsize="small")
    save_figure(fig, path)


def plot_mu_components(histories: dict[str, HistoryRecord], evaluation: EvaluationRecord, path: Path) -> None:
    names = next(iter(histories.values())).components
    bars = {"mu_E (demonstrations)": evaluation.mu_expert_demos}
    for method in histories:
        bars[f"{method} mixture (evaluated)"] = evaluation.policies[f"{method}/mixture"].mu or []
    fig, ax = new_figure(figsize=(7, 4))
    width = 0.8 / len(bars)
    for j, (label, mu) in enumerate(bars.items()):
        ax.bar(np.arange(len(names)) + j * width, mu, width, label=label)
    ax.set_xticks(np.arange(len(names)) + width * (len(bars) - 1) / 2, names)
    ax.set(ylabel="discounted feature expectation", title="mu_E against each method's mixture", ylim=(0, 1))
    ax.legend(fontsize="small")
    save_figure(fig, path)


def chosen_policies(histories: dict[str, HistoryRecord]) -> list[str]:
    """The expert and, per method, the apprentice with the largest mixture weight."""
    names = ["expert"]
    for method, h in histories.items():
        mix = h.mixture
        names.append(f"{method}/apprentice_{mix.indices[int(np.argmax(mix.lam))]}")
    return names


def _draw_style(ax: Any, style: Style, goal: np.ndarray, axes: tuple[int, int], colour: Any) -> None:
    """The zone (its cross-section through the centre) or, in the side view, the approach cone's floor."""
    g = style.geometry
    a, b = axes
    if style.name == "avoid":
        centre = (g.zone_center[a], g.zone_center[b])
        ax.add_patch(Circle(centre, g.zone_radius, color="red", alpha=0.12, lw=0))
        ax.add_patch(Circle(centre, g.zone_radius, fill=False, color="red", lw=1))
    elif style.name == "above" and b == 2:
        floor, x = goal[2] + g.above_margin, goal[a]
        for side in (-1, 1):
            edge = x + side * g.above_radius
            ax.plot([edge, edge + side * 0.12], [floor, floor], color=colour, ls="--", lw=1)
            ax.plot([edge, edge], [goal[2], floor], color=colour, ls=":", lw=1)


def plot_paths(
    paths_file: Path,
    names: list[str],
    episodes: int,
    threshold: float,
    path: Path,
    style: Style | None = None,
) -> None:
    """The first ``episodes`` evaluation paths of each policy in ``names``: top and side views, with the
    style's zone, or its approach floor (dashed: stay above it while farther than the radius, dotted)."""
    with np.load(paths_file) as data:
        arrays = {k: data[k][:episodes] for k in data.files}
    fig, axes = new_figure(2, len(names), figsize=(4 * len(names), 8.5), squeeze=False)
    for col, name in enumerate(names):
        achieved, goals = arrays[f"{name}/achieved_goal"], arrays[f"{name}/desired_goal"]
        for row, (a, b, label) in enumerate(((0, 1, "top view (x, y)"), (0, 2, "side view (x, z)"))):
            ax = axes[row][col]
            for e in range(achieved.shape[0]):
                line = ax.plot(achieved[e, :, a], achieved[e, :, b], marker=".", ms=3, lw=1)[0]
                ax.plot(*achieved[e, 0, [a, b]], "o", color=line.get_color(), mfc="none")
                ax.plot(*goals[e, [a, b]], "*", color=line.get_color(), ms=14, mec="black")
                ax.add_patch(Circle(goals[e, [a, b]], threshold, color=line.get_color(), alpha=0.15))
                if style is not None and style.active:
                    _draw_style(ax, style, goals[e], (a, b), line.get_color())
            ax.set(
                title=f"{name}\n{label}", xlabel="xyz"[a] + " (m)", ylabel="xyz"[b] + " (m)", aspect="equal"
            )
    drawn = {
        "avoid": "; red = keep-out zone",
        "above": "; dashed = floor of the top-down approach",
    }.get(style.name if style is not None else "none", "")
    fig.suptitle(f"End-effector paths (o start, * goal, disc = 5 cm success radius{drawn})")
    fig.tight_layout()
    save_figure(fig, path)
