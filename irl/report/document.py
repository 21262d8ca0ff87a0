"""The report's text: the comparison table, the IRL summary lines, Markdown and self-contained HTML."""

import base64
import html
import importlib.metadata
from pathlib import Path
from typing import Any

LIBRARIES = (
    "torch",
    "stable-baselines3",
    "gymnasium",
    "panda-gym",
    "pybullet",
    "cvxpy",
    "numpy",
    "matplotlib",
)
COLUMNS = (
    "policy",
    "success (95% CI)",
    "return (95% CI)",
    "norm. success",
    "norm. return",
    "||mu - mu_E||",
    "train env steps",
)


def html_head(title: str) -> str:
    """The opening of a self-contained report page, up to and including ``<body>``."""
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:sans-serif;max-width:1200px;margin:2em auto}}table{{border-collapse:collapse}}
td,th{{border:1px solid #ccc;padding:4px 8px;text-align:right}}td:first-child{{text-align:left}}
img{{max-width:100%}}pre{{background:#f4f4f4;padding:1em}}</style></head><body>"""


def _fmt(value: float | None, digits: int = 3) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def table_rows(evaluation: dict[str, Any]) -> list[list[str]]:
    """One row of formatted cells per policy, in the order expert, random, apprentices, mixtures."""
    rows = []
    for name, entry in evaluation["policies"].items():
        lo, hi = entry["success_ci95"]
        rlo, rhi = entry["return_ci95"]
        rows.append(
            [
                name,
                f"{entry['success_rate']:.3f} ({lo:.3f}-{hi:.3f})",
                f"{entry['mean_return']:.2f} ({rlo:.2f} to {rhi:.2f})",
                _fmt(entry["normalised_success_rate"]),
                _fmt(entry["normalised_mean_return"]),
                f"{entry['mu_distance']:.4f}",
                str(entry["train_env_steps"]),
            ]
        )
    return rows


def markdown_table(rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def versions() -> dict[str, str]:
    """Installed versions of the main libraries, for the report's last section."""
    versions = {}
    for name in LIBRARIES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


#: Which policies each IRL number is measured over (see :func:`irl.pipeline.learn.history_record`).
BOUNDS_NOTE = (
    "The margin t is the distance from mu_E to what the policies pi^(0..n) found so far can reach, the "
    "random pi^(0) included (max-margin: the convex hull of their mu; projection: the point mu_bar of that "
    "hull). The mixture uses the apprentices pi^(1..n) only, so ||mu_E - mu_mix|| can exceed the final t."
)


def summary_lines(histories: dict[str, dict]) -> list[str]:
    """One line per method: why it stopped, the final margin, the mixture and what it cost."""
    lines = []
    for method, h in histories.items():
        mix = h["mixture"]
        lam = ", ".join(f"pi{i}: {v:.3f}" for i, v in zip(mix["indices"], mix["lambda"], strict=True))
        noise = (
            " (below the noise floor of mu_E: not distinguishable from convergence)"
            if h["final_t_below_noise_floor"]
            else ""
        )
        lines.append(
            f"{method}: stopped by {h['stop_reason']} after {len(h['iterations']) - 1} apprentice(s), "
            f"final t = {h['final_t']:.4f} over pi^(0..n){noise}; mixture of apprentices "
            f"lambda = [{lam}], ||mu_E - mu_mix|| = "
            f"{mix['distance_to_expert']:.4f} ({100 * mix['relative_distance']:.1f}% of ||mu_E||); "
            f"{h['apprentice_env_steps']} apprentice env steps, {h['wall_s']:.0f} s"
        )
    return lines


def markdown_document(rows, summary, figures, config_text, versions, evaluation) -> str:  # noqa: ANN001
    parts = [
        "# Apprenticeship learning report",
        f"True-task evaluation over {evaluation['episodes']} deterministic episodes per policy on seeds "
        "disjoint from training; success = end-effector within 5 cm of the goal at the last step. "
        "Normalised scores are (score - random) / (expert - random).",
        markdown_table(rows),
        "## IRL runs",
        BOUNDS_NOTE,
        *[f"- {line}" for line in summary],
        "## Figures",
        *[f"### {title}\n\n![{title}]({name})" for name, title in figures.items()],
        "## Configuration",
        f"```toml\n{config_text}```",
        "## Library versions",
        *[f"- {k} {v}" for k, v in versions.items()],
    ]
    return "\n\n".join(parts) + "\n"


def html_document(rows, summary, figures, config_text, versions, evaluation, out: Path) -> str:  # noqa: ANN001
    esc = html.escape
    head = "".join(f"<th>{esc(c)}</th>" for c in COLUMNS)
    body = "".join("<tr>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>" for r in rows)
    images = "".join(
        f"<h3>{esc(title)}</h3><img alt='{esc(title)}' src='data:image/png;base64,"
        f"{base64.b64encode((out / name).read_bytes()).decode()}'>"
        for name, title in figures.items()
    )
    return f"""{html_head("Apprenticeship learning report")}
<h1>Apprenticeship learning report</h1>
<p>True-task evaluation over {evaluation["episodes"]} deterministic episodes per policy on seeds disjoint from
training; success = end-effector within 5 cm of the goal at the last step. Normalised scores are
(score - random) / (expert - random).</p>
<table><tr>{head}</tr>{body}</table>
<h2>IRL runs</h2><p>{esc(BOUNDS_NOTE)}</p><ul>{"".join(f"<li>{esc(s)}</li>" for s in summary)}</ul>
<h2>Figures</h2>{images}
<h2>Configuration</h2><pre>{esc(config_text)}</pre>
<h2>Library versions</h2><ul>{"".join(f"<li>{esc(k)} {esc(v)}</li>" for k, v in versions.items())}</ul>
</body></html>
"""
