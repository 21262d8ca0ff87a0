"""The RL step under its own reward: each apprentice's shortfall against the expert, as a figure, a table
and one sentence saying where the RL step, not the IRL, is the limit (:mod:`irl.maths.shortfall`)."""

from pathlib import Path

import numpy as np

from irl.pipeline.schemas import HistoryRecord
from irl.report.figures import integer_iterations_and_legend, new_figure, save_figure

COLUMNS = (
    "method",
    "apprentice",
    "env steps (rounds more)",
    "w . (mu_E - mu) (2 se)",
    "beyond noise",
    "beyond noise and stop_gap",
)

#: What the apprentices table says before it.
NOTE = (
    "Each apprentice's shortfall under its own reward, s_i = (w_i / ||w_i||) . (mu_E - mu_i), with twice "
    "its standard error (from mu_E's and mu_i's). The expert is a feasible policy, so an apprentice optimal "
    "for w_i has s_i <= 0 up to noise; one beyond twice its standard error and the early-stop gap "
    "([apprentice] stop_gap, where its training may end) fell short of its w: there the RL step, not the "
    "IRL, is the limit. With [apprentice] extend_rounds, an apprentice found short on check rollouts of "
    "its own trained more rounds (counted here) before its mu was estimated."
)


def shortfall_rows(histories: dict[str, HistoryRecord]) -> list[list[str]]:
    """One row per apprentice of every method that has a recorded shortfall."""
    return [
        [
            method,
            str(it.index),
            f"{it.metrics.get('timesteps', 0):,} ({it.metrics.get('extend_rounds', 0)})",
            f"{it.shortfall:.4f} ({2 * (it.shortfall_stderr or 0.0):.4f})",
            "yes" if it.beyond(0.0) else "no",
            "yes" if it.beyond(h.shortfall_tolerance) else "no",
        ]
        for method, h in histories.items()
        for it in h.apprentices
        if it.shortfall is not None
    ]


def shortfall_finding(histories: dict[str, HistoryRecord]) -> str | None:
    """One sentence: which apprentices fell short of their own w, or that none did (None: no shortfall
    recorded, a history written before it was)."""
    recorded = {m: h for m, h in histories.items() if h.largest_shortfall is not None}
    if not recorded:
        return None
    tolerance = next(iter(recorded.values())).shortfall_tolerance  # [apprentice] stop_gap: one per run
    short = {m: h.short_of_their_w for m, h in recorded.items() if h.short_of_their_w}
    if not short:
        largest = max(h.largest_shortfall or 0.0 for h in recorded.values())
        noisy = sum(it.beyond(0.0) for h in recorded.values() for it in h.apprentices)
        if noisy:
            return (
                f"No apprentice falls short of the expert under its own w by more than noise and the "
                f"early-stop gap {tolerance:g} explain, but {noisy} fall short beyond noise alone (up to "
                f"{largest:.4f}), inside the gap their training may stop at: the RL step may be the limit."
            )
        return (
            "Every apprentice is within noise of the expert under its own w "
            f"(largest shortfall {largest:.4f}): the RL step met its rewards, so the margins measure the IRL."
        )
    parts = []
    for method, indices in short.items():
        h = recorded[method]
        worst = max(it.shortfall or 0.0 for it in h.apprentices if it.index in indices)
        parts.append(f"{method} apprentice(s) {', '.join(map(str, indices))} (up to {worst:.4f})")
    return (
        "The RL step, not the IRL, is the limit at "
        + "; ".join(parts)
        + f": each falls short of the expert under its own w by more than twice its standard error and "
        f"the early-stop gap {tolerance:g} explain, so the loop's later w's chase the learner's failure."
    )


def plot_shortfall(histories: dict[str, HistoryRecord], path: Path) -> None:
    """Per iteration, each apprentice's shortfall with twice its standard error; the early-stop gap
    dashed; apprentices beyond it and noise ringed."""
    fig, ax = new_figure(figsize=(7, 4))
    for method, h in histories.items():
        its = [it for it in h.apprentices if it.shortfall is not None]
        index = np.array([it.index for it in its])
        value = np.array([it.shortfall for it in its], dtype=np.float64)
        error = 2 * np.array([it.shortfall_stderr or 0.0 for it in its])
        ax.errorbar(index, value, yerr=error, marker="o", capsize=3, label=method)
        flagged = np.array([it.beyond(h.shortfall_tolerance) for it in its], dtype=bool)
        if flagged.any():
            ax.scatter(index[flagged], value[flagged], s=160, facecolors="none", edgecolors="red")
    tolerance = next(iter(histories.values())).shortfall_tolerance if histories else 0.0
    ax.axhline(tolerance, color="black", ls="--", label=f"early-stop gap ({tolerance:g})")
    ax.axhline(0.0, color="grey", lw=0.5)
    ax.set(
        xlabel="iteration i",
        ylabel="(w_i / ||w_i||) . (mu_E - mu_i)",
        title="Shortfall of each apprentice under its own w (red ring: beyond noise and the gap)",
    )
    integer_iterations_and_legend(ax, fontsize="small")
    save_figure(fig, path)
