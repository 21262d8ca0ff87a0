"""The sweep's report: statistics over seeds as a table and a figure of every seed's score."""

import base64
import html
from pathlib import Path
from typing import Any

import numpy as np

from common.files import write_text
from irl.report.document import html_head
from irl.report.figures import new_figure, save_figure

METRICS = {
    "success_rate": "true success",
    "normalised_mean_return": "normalised return",
    "violation_rate": "style violation",
}


def _metrics(summary: dict[str, Any]) -> dict[str, str]:
    """The metrics some policy has over seeds (no style column without a style)."""
    return {m: label for m, label in METRICS.items() if any(p[m] for p in summary["policies"].values())}


def _cell(stats: dict[str, Any] | None, key: str, digits: int = 3) -> str:
    if stats is None:
        return "n/a"
    ci = stats[f"{key}_ci95"]
    interval = "" if ci is None else f" ({ci[0]:.{digits}f}-{ci[1]:.{digits}f})"
    return f"{stats[key]:.{digits}f}{interval}"


def plot_seeds(summary: dict[str, Any], path: Path) -> None:
    """Per policy and metric: every seed's score, and the IQM with its 95% bootstrap interval."""
    metrics = _metrics(summary)
    fig, axes = new_figure(1, len(metrics), figsize=(6 * len(metrics), 4), squeeze=False)
    names = list(summary["policies"])
    for ax, (metric, label) in zip(axes[0], metrics.items(), strict=True):
        for i, name in enumerate(names):
            stats = summary["policies"][name][metric]
            if stats is None:
                continue
            values = np.asarray(stats["values"], dtype=np.float64)
            ax.plot(np.full(values.size, i) + np.linspace(-0.15, 0.15, values.size), values, "o", alpha=0.6)
            ci = stats["iqm_ci95"] or [stats["iqm"], stats["iqm"]]
            ax.errorbar(
                [i + 0.3], [stats["iqm"]], yerr=[[stats["iqm"] - ci[0]], [ci[1] - stats["iqm"]]], fmt="ks"
            )
        ax.set_xticks(range(len(names)), names, rotation=20)
        ax.set(title=f"{label}: seeds (dots), IQM with 95% CI (square)", ylabel=label)
    save_figure(fig, path)


def write_sweep_report(summary: dict[str, Any], out: Path) -> None:
    """``index.html`` (self-contained) with the statistics table, convergence per method and the figure."""
    plot_seeds(summary, out / "seeds.png")
    esc = html.escape
    metrics = _metrics(summary)
    rows = "".join(
        f"<tr><td>{esc(name)}</td>"
        + "".join(f"<td>{_cell(stats[m], k)}</td>" for m in metrics for k in ("mean", "iqm"))
        + "</tr>"
        for name, stats in summary["policies"].items()
    )
    head = "".join(
        f"<th>{esc(label)} {k} (95% CI)</th>" for label in metrics.values() for k in ("mean", "IQM")
    )
    methods = "".join(
        f"<li>{esc(m)}: converged in {s['converged_seeds']} of {summary['finished']} seeds; apprentices "
        f"{_cell(s['apprentices'], 'mean', 2)} (mean), apprentice env steps "
        f"{_cell(s['apprentice_env_steps'], 'mean', 0)} (mean)</li>"
        for m, s in summary["methods"].items()
    )
    failed = (
        "".join(f"<li>seed {esc(s)}: {esc(e)}</li>" for s, e in summary["failed"].items()) or "<li>none</li>"
    )
    image = base64.b64encode((out / "seeds.png").read_bytes()).decode()
    write_text(
        out / "index.html",
        f"""{html_head("Sweep report")}
<h1>Sweep over seeds {esc(", ".join(map(str, summary["seeds"])))}</h1>
<p>{summary["finished"]} of {len(summary["seeds"])} seeds finished. Per policy, across finished seeds: the
mean and the interquartile mean (IQM, <code>trim_mean(x, 0.25)</code>), each with a 95% percentile-bootstrap
interval over seeds. Success is each seed's true-task success rate on its evaluation episodes.</p>
<table><tr><th>policy</th>{head}</tr>{rows}</table>
<h2>Methods</h2><ul>{methods}</ul>
<p>Env steps per seed (expert and apprentices): {_cell(summary["env_steps"], "mean", 0)}; wall seconds per
seed: {_cell(summary["wall_s"], "mean", 1)} (means with 95% CI).</p>
<h2>Failed seeds</h2><ul>{failed or "<li>none</li>"}</ul>
<h2>Every seed</h2><img alt="scores per seed" src="data:image/png;base64,{image}">
</body></html>
""",
    )
