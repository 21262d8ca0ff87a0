"""The report stage: tables and figures built only from the run's files, never by retraining."""

import base64
import html
import importlib.metadata
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure  # the object API needs no GUI backend and keeps no global state
from matplotlib.patches import Circle
from matplotlib.ticker import MaxNLocator

from features.maps import REACH_THRESHOLD
from irl.artifacts import atomic_path, write_text
from irl.config import Config
from irl.history import load_history
from irl.rundir import RunPaths
from irl.scoring import load_evaluation
from irl.stages import Log, require, skip_if_up_to_date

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


def _subplots(nrows: int = 1, ncols: int = 1, figsize: tuple[float, float] = (6, 4), **kwargs: Any) -> Any:
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(nrows, ncols, **kwargs)


def _save(fig: Any, path: Path) -> None:
    with atomic_path(path) as tmp, open(tmp, "wb") as handle:
        fig.savefig(handle, format="png", dpi=110, bbox_inches="tight")


def plot_margins(histories: dict[str, dict], path: Path) -> None:
    fig, ax = _subplots(figsize=(6, 4))
    for method, h in histories.items():
        its = [it for it in h["iterations"] if it["t"] is not None]
        xs = [it["index"] for it in its] + [len(h["iterations"])]
        ax.plot(xs, [it["t"] for it in its] + [h["final_t"]], marker="o", label=method)
    any_h = next(iter(histories.values()))
    ax.axhline(any_h["noise_floor"], color="grey", ls="--", label="noise floor of mu_E (||stderr||)")
    ax.axhline(any_h["epsilon"], color="black", ls=":", label="epsilon")
    ax.set(xlabel="iteration i", ylabel="margin t^(i)", title="Margin t per iteration", yscale="log")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.legend()
    _save(fig, path)


def plot_distance_and_success(histories: dict[str, dict], evaluation: dict, path: Path) -> None:
    fig, (left, right) = _subplots(1, 2, figsize=(11, 4))
    for method, h in histories.items():
        its = h["iterations"]
        left.plot(
            [it["index"] for it in its], [it["distance_to_expert"] for it in its], marker="o", label=method
        )
        apprentices = [it["index"] for it in its[1:]]
        success = [evaluation["policies"][f"{method}/apprentice_{i}"]["success_rate"] for i in apprentices]
        right.plot(apprentices, success, marker="o", label=method)
    right.axhline(evaluation["policies"]["expert"]["success_rate"], color="green", ls="--", label="expert")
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
    for ax in (left, right):
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.legend()
    _save(fig, path)


def plot_weights(histories: dict[str, dict], path: Path) -> None:
    fig, axes = _subplots(1, len(histories), figsize=(6 * len(histories), 4), squeeze=False)
    for ax, (method, h) in zip(axes[0], histories.items(), strict=True):
        its = [it for it in h["iterations"] if it["w"] is not None]
        names, width = h["components"], 0.8 / max(1, len(its))
        for j, it in enumerate(its):
            w = np.asarray(it["w"]) / np.linalg.norm(it["w"])
            ax.bar(np.arange(len(names)) + j * width, w, width, label=f"w^({it['index']})")
        ax.set_xticks(np.arange(len(names)) + width * (len(its) - 1) / 2, names)
        ax.axhline(0, color="black", lw=0.5)
        ax.set(title=f"{method}: learned w per iteration (unit norm)", ylabel="weight")
        ax.legend(fontsize="small")
    _save(fig, path)


def plot_mu_components(histories: dict[str, dict], evaluation: dict, path: Path) -> None:
    names = next(iter(histories.values()))["components"]
    bars = {"mu_E (demonstrations)": evaluation["mu_expert_demos"]}
    for method in histories:
        bars[f"{method} mixture (evaluated)"] = evaluation["policies"][f"{method}/mixture"]["mu"]
    fig, ax = _subplots(figsize=(7, 4))
    width = 0.8 / len(bars)
    for j, (label, mu) in enumerate(bars.items()):
        ax.bar(np.arange(len(names)) + j * width, mu, width, label=label)
    ax.set_xticks(np.arange(len(names)) + width * (len(bars) - 1) / 2, names)
    ax.set(ylabel="discounted feature expectation", title="mu_E against each method's mixture", ylim=(0, 1))
    ax.legend(fontsize="small")
    _save(fig, path)


def chosen_policies(histories: dict[str, dict]) -> list[str]:
    """The expert and, per method, the apprentice with the largest mixture weight."""
    names = ["expert"]
    for method, h in histories.items():
        mix = h["mixture"]
        names.append(f"{method}/apprentice_{mix['indices'][int(np.argmax(mix['lambda']))]}")
    return names


def plot_paths(paths_file: Path, names: list[str], threshold: float, path: Path) -> None:
    with np.load(paths_file) as data:
        arrays = {k: data[k] for k in data.files}
    fig, axes = _subplots(2, len(names), figsize=(4 * len(names), 8.5), squeeze=False)
    for col, name in enumerate(names):
        achieved, goals = arrays[f"{name}/achieved_goal"], arrays[f"{name}/desired_goal"]
        for row, (a, b, label) in enumerate(((0, 1, "top view (x, y)"), (0, 2, "side view (x, z)"))):
            ax = axes[row][col]
            for e in range(achieved.shape[0]):
                line = ax.plot(achieved[e, :, a], achieved[e, :, b], marker=".", ms=3, lw=1)[0]
                ax.plot(*achieved[e, 0, [a, b]], "o", color=line.get_color(), mfc="none")
                ax.plot(*goals[e, [a, b]], "*", color=line.get_color(), ms=14, mec="black")
                ax.add_patch(Circle(goals[e, [a, b]], threshold, color=line.get_color(), alpha=0.15))
            ax.set(
                title=f"{name}\n{label}", xlabel="xyz"[a] + " (m)", ylabel="xyz"[b] + " (m)", aspect="equal"
            )
    fig.suptitle("End-effector paths (o start, * goal, disc = 5 cm success radius)")
    fig.tight_layout()
    _save(fig, path)


def _versions() -> dict[str, str]:
    versions = {}
    for name in LIBRARIES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def run_report(config: Config, paths: RunPaths, force: bool, log: Log) -> None:
    """Write ``report/index.html``, ``report/report.md`` and the PNG figures from the run's files."""
    methods = list(config.irl.methods)
    earlier = [(paths.expert_metrics, "expert"), (paths.demos, "demos"), (paths.expert_features, "features")]
    earlier += [(paths.history(m), f"learn --method {m}") for m in methods] + [(paths.evaluation, "evaluate")]
    for path, stage in earlier:  # the first missing artifact names the stage to run
        require(path, stage)
    out = paths.report_dir
    if skip_if_up_to_date("report", config, paths, force, log):
        return
    evaluation = load_evaluation(paths.evaluation)
    histories = {m: load_history(paths.history(m), m) for m in methods}
    figures = {
        "margins.png": "Margin t per iteration, both methods, with the Monte-Carlo noise floor of mu_E",
        "distance_success.png": "||mu_i - mu_E|| and true success per iteration",
        "weights.png": "Learned reward weights w per iteration, by feature component",
        "mu_components.png": "mu_E against each method's mixture, per feature component",
        "paths.png": "End-effector paths of the expert and the chosen apprentices",
    }
    plot_margins(histories, out / "margins.png")
    plot_distance_and_success(histories, evaluation, out / "distance_success.png")
    plot_weights(histories, out / "weights.png")
    plot_mu_components(histories, evaluation, out / "mu_components.png")
    plot_paths(paths.evaluation_paths, chosen_policies(histories), REACH_THRESHOLD, out / "paths.png")
    rows = table_rows(evaluation)
    summary = _summary_lines(histories)
    config_text = paths.config.read_text(encoding="utf-8")
    versions = _versions()
    write_text(out / "report.md", _markdown(rows, summary, figures, config_text, versions, evaluation))
    write_text(out / "index.html", _html(rows, summary, figures, config_text, versions, evaluation, out))
    log(f"report: {out / 'index.html'}")


def _summary_lines(histories: dict[str, dict]) -> list[str]:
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
            f"final t = {h['final_t']:.4f}{noise}; mixture lambda = [{lam}], ||mu_E - mu_mix|| = "
            f"{mix['distance_to_expert']:.4f} ({100 * mix['relative_distance']:.1f}% of ||mu_E||); "
            f"{h['apprentice_env_steps']} apprentice env steps, {h['wall_s']:.0f} s"
        )
    return lines


def _markdown(rows, summary, figures, config_text, versions, evaluation) -> str:  # noqa: ANN001
    parts = [
        "# Apprenticeship learning report",
        f"True-task evaluation over {evaluation['episodes']} deterministic episodes per policy on seeds "
        "disjoint from training; success = end-effector within 5 cm of the goal at the last step. "
        "Normalised scores are (score - random) / (expert - random).",
        markdown_table(rows),
        "## IRL runs",
        *[f"- {line}" for line in summary],
        "## Figures",
        *[f"### {title}\n\n![{title}]({name})" for name, title in figures.items()],
        "## Configuration",
        f"```toml\n{config_text}```",
        "## Library versions",
        *[f"- {k} {v}" for k, v in versions.items()],
    ]
    return "\n\n".join(parts) + "\n"


def _html(rows, summary, figures, config_text, versions, evaluation, out: Path) -> str:  # noqa: ANN001
    esc = html.escape
    head = "".join(f"<th>{esc(c)}</th>" for c in COLUMNS)
    body = "".join("<tr>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>" for r in rows)
    images = "".join(
        f"<h3>{esc(title)}</h3><img alt='{esc(title)}' src='data:image/png;base64,"
        f"{base64.b64encode((out / name).read_bytes()).decode()}'>"
        for name, title in figures.items()
    )
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>Apprenticeship learning report</title>
<style>body{{font-family:sans-serif;max-width:1200px;margin:2em auto}}table{{border-collapse:collapse}}
td,th{{border:1px solid #ccc;padding:4px 8px;text-align:right}}td:first-child{{text-align:left}}
img{{max-width:100%}}pre{{background:#f4f4f4;padding:1em}}</style></head><body>
<h1>Apprenticeship learning report</h1>
<p>True-task evaluation over {evaluation["episodes"]} deterministic episodes per policy on seeds disjoint from
training; success = end-effector within 5 cm of the goal at the last step. Normalised scores are
(score - random) / (expert - random).</p>
<table><tr>{head}</tr>{body}</table>
<h2>IRL runs</h2><ul>{"".join(f"<li>{esc(s)}</li>" for s in summary)}</ul>
<h2>Figures</h2>{images}
<h2>Configuration</h2><pre>{esc(config_text)}</pre>
<h2>Library versions</h2><ul>{"".join(f"<li>{esc(k)} {esc(v)}</li>" for k, v in versions.items())}</ul>
</body></html>
"""
