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
    "reached_and_kept_rate": "reached with the style kept",
}


def _metrics(summary: dict[str, Any]) -> dict[str, str]:
    """The metrics some policy has over seeds (no style column without a style)."""
    return {m: label for m, label in METRICS.items() if any(p.get(m) for p in summary["policies"].values())}


def _cell(stats: dict[str, Any] | None, key: str, digits: int = 3) -> str:
    if stats is None:
        return "n/a"
    ci = stats[f"{key}_ci95"]
    interval = "" if ci is None else f" ({ci[0]:.{digits}f}-{ci[1]:.{digits}f})"
    return f"{stats[key]:.{digits}f}{interval}"


def plot_seeds(summary: dict[str, Any], path: Path) -> None:
    """Per policy and metric: every seed's score, and the IQM with its 95% bootstrap interval."""
    metrics = _metrics(summary)
    if not metrics:  # no seed finished: the report lists why
        fig, ax = new_figure()
        ax.text(0.5, 0.5, "no seed finished", ha="center", va="center")
        ax.axis("off")
        save_figure(fig, path)
        return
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


def _stats_table(summary: dict[str, Any]) -> str:
    """Per policy, mean and IQM of each metric with their intervals, as an HTML table."""
    esc = html.escape
    metrics = _metrics(summary)
    rows = "".join(
        f"<tr><td>{esc(name)}</td>"
        + "".join(f"<td>{_cell(stats.get(m), k)}</td>" for m in metrics for k in ("mean", "iqm"))
        + "</tr>"
        for name, stats in summary["policies"].items()
    )
    head = "".join(
        f"<th>{esc(label)} {k} (95% CI)</th>" for label in metrics.values() for k in ("mean", "IQM")
    )
    return f"<table><tr><th>policy</th>{head}</tr>{rows}</table>"


def write_sweep_report(summary: dict[str, Any], out: Path) -> None:
    """``index.html`` (self-contained): a sweep over seeds, or over the cells of a grid."""
    if "grid" in summary:
        write_grid_report(summary, out)
        return
    plot_seeds(summary, out / "seeds.png")
    esc = html.escape
    methods = "".join(
        f"<li>{esc(m)}: converged in {s['converged_seeds']} of {summary['finished']} seeds; apprentices "
        f"{_cell(s['apprentices'], 'mean', 2)} (mean), apprentice env steps "
        f"{_cell(s['apprentice_env_steps'], 'mean', 0)} (mean); largest shortfall under its own w "
        f"{_cell(s.get('largest_shortfall'), 'iqm', 4)} (IQM), apprentices short of their w "
        f"{_cell(s.get('short_of_their_w'), 'mean', 1)} (mean)</li>"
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
{_stats_table(summary)}
{_goals_section(summary)}
<h2>Methods</h2><ul>{methods}</ul>
{_transfer_section(summary)}
<p>Env steps per seed (expert and apprentices): {_cell(summary["env_steps"], "mean", 0)}; wall seconds per
seed: {_cell(summary["wall_s"], "mean", 1)} (means with 95% CI).</p>
<h2>Failed seeds</h2><ul>{failed}</ul>
<h2>Every seed</h2><img alt="scores per seed" src="data:image/png;base64,{image}">
</body></html>
""",
    )


#: The one rule for "learner-limited", in the report and the docs alike: a condition whose yardstick
#: (the learner on the true reward) is not clearly above this success, the lower end of the 95% interval
#: of its IQM over seeds below it. The recovered rewards' agents there measure the learner, not the reward.
YARDSTICK_WORKS = 0.9


def learner_limited(yardstick_success: dict[str, Any]) -> bool:
    """Whether a yardstick's success (IQM over seeds with its interval) leaves its condition
    learner-limited: the interval's lower end (the IQM itself where a single seed gives none) below
    :data:`YARDSTICK_WORKS`."""
    ci = yardstick_success.get("iqm_ci95")
    return (yardstick_success["iqm"] if ci is None else ci[0]) < YARDSTICK_WORKS


def transfer_findings(transfer: dict[str, Any]) -> list[str]:
    """One sentence per condition (env, fresh or fine-tuned): learner-limited where its yardstick fails,
    else where each recovered reward's agent lies against the yardstick (IQM intervals apart or not)."""
    sentences = []
    conditions = sorted({who.split(" in ", 1)[1] for who in transfer})
    for env in conditions:
        for start, prefix in (("fresh", ""), ("fine-tuned", "fine-tuned/")):
            yardstick = transfer.get(f"{prefix}true-reward in {env}", {})
            reached = yardstick.get("success_rate")
            if reached is None:
                continue
            label = f"{start} agents in {env}"
            if learner_limited(reached):
                sentences.append(
                    f"{label}: learner-limited (the yardstick's IQM success {_cell(reached, 'iqm')} is not "
                    f"clearly above {YARDSTICK_WORKS:g}); the recovered rewards' agents there are not read "
                    "as their failure."
                )
                continue
            verdicts = []
            for who, stats in transfer.items():
                method, _, where = who.partition(" in ")
                if where != env or not method.startswith(prefix) or "(as it is)" in method:
                    continue
                method = method.removeprefix(prefix)
                if method in ("true-reward", "task-only") or "/" in method:
                    continue
                verdicts.append(_compared(method, stats, yardstick, "it"))
            said = "; ".join(verdicts) or "no recovered reward trained"
            reaches = _with_violation("the yardstick reaches", yardstick)
            sentences.append(f"{label}: {reaches}; {said}.")
        bc = transfer.get(f"bc (as it is) in {env}")
        mixtures = {
            who.split(" (as it is)")[0]: stats
            for who, stats in transfer.items()
            if who.endswith(f"/mixture (as it is) in {env}")
        }
        if bc is not None and mixtures:
            verdicts = [_compared(name, stats, bc, "it") for name, stats in mixtures.items()]
            sentences.append(
                f"as they are in {env}: {_with_violation('BC', bc)}; " + "; ".join(verdicts) + "."
            )
    return sentences


def _goals_section(summary: dict[str, Any]) -> str:
    """Under a goal region: one sentence per side of it (the table's "(unseen goals)" rows)."""
    sentences = goal_findings(summary["policies"])
    if not sentences:
        return ""
    items = "".join(f"<li>{html.escape(sentence)}</li>" for sentence in sentences)
    return (
        "<h2>Goals the demonstrations never saw</h2><p>The demonstrations hold only goals inside "
        "<code>[demos] goal_region</code>; each policy is scored on the goals outside it (unseen) and "
        f"inside (seen) apart, IQM over seeds with 95% bootstrap intervals.</p><ul>{items}</ul>"
    )


def _transfer_section(summary: dict[str, Any]) -> str:
    """The transfer agents over seeds (``irl sweep --transfer``): a table and one sentence per condition."""
    transfer = summary.get("transfer")
    if not transfer:
        return ""
    esc = html.escape
    findings = "".join(f"<li>{esc(sentence)}</li>" for sentence in transfer_findings(transfer))
    return (
        "<h2>Transfer over seeds</h2><p>Each seed's `irl transfer`: every recovered reward's agent (fresh, "
        "and fine-tuned from the env's task-only agent), the yardstick on the true reward and, under a start "
        f"box, the run's policies as they are.</p>{_stats_table({'policies': transfer})}<ul>{findings}</ul>"
    )


#: The policies a curve draws, by name or by the ending of a method's policy (its mixture, its apprentice
#: closest to mu_E); task-only as a dashed line.
CURVE_POLICIES = ("expert", "bc", "/mixture", "/closest")


def _curve_axis(summary: dict[str, Any]) -> tuple[str, list[str], list[float]] | None:
    """The grid's one numeric key, its cells in order of value and the values; None for another grid."""
    if len(summary["grid"]) != 1:
        return None
    [key] = summary["grid"]
    cells = summary["cells"]
    values = {name: cell["values"][key] for name, cell in cells.items()}
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in values.values()):
        return None
    order = sorted(cells, key=lambda name: values[name])
    return key, order, [float(values[name]) for name in order]


#: The adversarial learners a curve draws beside them (after `irl sweep --peers`), each as it ended.
PEER_POLICIES = ("gail-her", "airl-her", "gail", "airl")


def _curve_names(summary: dict[str, Any]) -> list[str]:
    names = {n for cell in summary["cells"].values() for n in cell["policies"]}
    drawn = [n for n in sorted(names) if n in CURVE_POLICIES or n.endswith(CURVE_POLICIES[2:])]
    return drawn + [n for n in PEER_POLICIES if n in names]


def _irl_outputs(summary: dict[str, Any]) -> list[str]:
    return [n for n in _curve_names(summary) if n.endswith(CURVE_POLICIES[2:])]


def _iqm_band(stats: dict[str, Any] | None) -> tuple[float, float, float]:
    if stats is None:
        return (np.nan, np.nan, np.nan)
    low, high = stats["iqm_ci95"] or (stats["iqm"], stats["iqm"])
    return stats["iqm"], low, high


def plot_curve(summary: dict[str, Any], path: Path) -> None:
    """Per metric against the grid's key: each policy's IQM over seeds with its 95% interval (task-only
    dashed), and mu_E's noise floor."""
    axis = _curve_axis(summary)
    assert axis is not None
    key, order, xs = axis
    cells = summary["cells"]
    metrics = {m: label for m, label in METRICS.items() if m != "normalised_mean_return"}
    metrics = {m: label for m, label in metrics.items() if any(_metrics(cells[c]).get(m) for c in order)}
    fig, axes = new_figure(1, len(metrics) + 1, figsize=(5 * (len(metrics) + 1), 4), squeeze=False)
    for ax, (metric, label) in zip(axes[0], metrics.items(), strict=False):
        for name in [*_curve_names(summary), "task-only"]:
            bands = np.array([_iqm_band(cells[c]["policies"].get(name, {}).get(metric)) for c in order])
            if np.isnan(bands[:, 0]).all():
                continue
            style = {"ls": "--", "color": "red"} if name == "task-only" else {"marker": "o"}
            (line,) = ax.plot(xs, bands[:, 0], label=name, **style)
            ax.fill_between(xs, bands[:, 1], bands[:, 2], alpha=0.15, color=line.get_color())
        ax.set(xlabel=key, ylabel=label, ylim=(-0.05, 1.05), title=f"{label}: IQM over seeds, 95% CI")
        ax.legend(fontsize="small")
    floor = np.array([_iqm_band(cells[c]["noise_floor"]) for c in order])
    noise = axes[0][-1]
    noise.plot(xs, floor[:, 0], marker="o", color="grey")
    noise.fill_between(xs, floor[:, 1], floor[:, 2], alpha=0.15, color="grey")
    noise.set(xlabel=key, ylabel="||stderr(mu_E)||", title="Noise floor of mu_E")
    for ax in axes[0]:
        if min(xs) > 0 and max(xs) / min(xs) >= 10:
            ax.set_xscale("log")
    save_figure(fig, path)


def _apart(a: dict[str, Any] | None, b: dict[str, Any] | None) -> int:
    """+1 when a's IQM interval lies wholly above b's, -1 below, 0 when they overlap or one is missing."""
    if a is None or b is None or a["iqm_ci95"] is None or b["iqm_ci95"] is None:
        return 0
    if a["iqm_ci95"][0] > b["iqm_ci95"][1]:
        return 1
    return -1 if a["iqm_ci95"][1] < b["iqm_ci95"][0] else 0


#: How a sentence says that a policy's IQM interval lies above (+1), below (-1) or across (0) another's
#: ("{}": BC, the yardstick): a violation rate above the other's is the style broken more often.
VERDICTS = {
    "success_rate": {1: "above {}", -1: "below {}", 0: "not apart from {}"},
    "violation_rate": {
        1: "worse than {} (breaks the style more often)",
        -1: "better than {} (breaks the style less often)",
        0: "not apart from {}",
    },
}


def _verdict(metric: str, stats: dict[str, Any] | None, other: dict[str, Any] | None, than: str) -> str:
    return VERDICTS[metric][_apart(stats, other)].format(than)


def _compared(name: str, scores: dict[str, Any], other: dict[str, Any], than: str) -> str:
    """``name``'s success against ``other``'s, and its violation where both have one."""
    said = (
        f"{name} {_cell(scores.get('success_rate'), 'iqm')} is "
        f"{_verdict('success_rate', scores.get('success_rate'), other.get('success_rate'), than)}"
    )
    if scores.get("violation_rate") and other.get("violation_rate"):
        said += (
            f", violation {_cell(scores['violation_rate'], 'iqm')} "
            f"{_verdict('violation_rate', scores['violation_rate'], other['violation_rate'], than)}"
        )
    return said


def _with_violation(name: str, scores: dict[str, Any]) -> str:
    violation = scores.get("violation_rate")
    return f"{name} {_cell(scores.get('success_rate'), 'iqm')}" + (
        f" (violation {_cell(violation, 'iqm')})" if violation else ""
    )


def goal_findings(policies: dict[str, Any]) -> list[str]:
    """Under a goal region, one sentence per side (goals unseen, then seen in the demonstrations): where
    each mixture and closest apprentice lies against BC there, in success and violation."""
    sentences = []
    for part in ("unseen", "seen"):
        bc = policies.get(f"bc ({part} goals)")
        if bc is None:
            continue
        outputs = [
            _compared(name.removesuffix(f" ({part} goals)"), scores, bc, "BC")
            for name, scores in policies.items()
            if name.endswith((f"/mixture ({part} goals)", f"/closest ({part} goals)"))
        ]
        said = "; ".join(outputs) or "no IRL method in this run"
        sentences.append(f"on {part} goals: {_with_violation('BC', bc)}; {said}.")
    return sentences


def _along_axis(summary: dict[str, Any], metric: str, name: str, other: str, than: str) -> str:
    """Where ``name``'s IQM interval of ``metric`` lies against ``other``'s, cell by cell along the axis:
    "above BC at N = 1, 2; not apart from BC at N = 100"."""
    key, order, _ = _curve_axis(summary) or ("", [], [])
    cells = summary["cells"]
    verdicts: dict[str, list[str]] = {}  # in the order they first hold along the axis
    for cell in order:
        policies = cells[cell]["policies"]
        sign = _apart(policies.get(name, {}).get(metric), policies.get(other, {}).get(metric))
        verdicts.setdefault(VERDICTS[metric][sign].format(than), []).append(str(cells[cell]["values"][key]))
    return "; ".join(f"{v} at {key} = {', '.join(at)}" for v, at in verdicts.items())


def curve_finding(summary: dict[str, Any], metric: str = "success_rate") -> str:
    """Where BC and each method's mixture (and each adversarial peer) differ (IQM intervals apart) along
    the grid, and where not."""
    axis = _curve_axis(summary)
    if axis is None or not any(_metrics(cell).get(metric) for cell in summary["cells"].values()):
        return ""  # no curve, or no such metric here (a violation rate without a style)
    peers = [n for n in _curve_names(summary) if n in PEER_POLICIES]
    parts = [
        f"{name} is {_along_axis(summary, metric, name, 'bc', 'BC')}"
        for name in _irl_outputs(summary) + peers
    ]
    if not parts:
        return ""
    return f"In {METRICS[metric]} (IQM over seeds, 95% bootstrap intervals): " + "; ".join(parts) + "."


def peers_finding(summary: dict[str, Any], metric: str = "success_rate") -> str:
    """Where each IRL output lies against each adversarial peer (IQM intervals apart or not), along the
    grid; "" without a curve or a peer."""
    axis = _curve_axis(summary)
    if axis is None or not any(_metrics(cell).get(metric) for cell in summary["cells"].values()):
        return ""
    peers = [n for n in _curve_names(summary) if n in PEER_POLICIES]
    parts = [
        f"{name} is {_along_axis(summary, metric, name, peer, peer)}"
        for peer in peers
        for name in _irl_outputs(summary)
    ]
    if not parts:
        return ""
    return f"Against the adversarial peers, in {METRICS[metric]}: " + "; ".join(parts) + "."


def _curve_table(summary: dict[str, Any], metric: str) -> str:
    """Policies by cell: the IQM of ``metric`` over seeds with its interval."""
    esc = html.escape
    axis = _curve_axis(summary)
    order = axis[1] if axis else list(summary["cells"])
    cells = summary["cells"]
    head = "".join(f"<th>{esc(c)}</th>" for c in order)
    rows = "".join(
        f"<tr><td>{esc(name)}</td>"
        + "".join(f"<td>{_cell(cells[c]['policies'].get(name, {}).get(metric), 'iqm')}</td>" for c in order)
        + "</tr>"
        for name in [*_curve_names(summary), "task-only"]
        if any(cells[c]["policies"].get(name, {}).get(metric) for c in order)
    )
    floor = "".join(f"<td>{_cell(cells[c]['noise_floor'], 'iqm', 4)}</td>" for c in order)
    methods = sorted({m for c in order for m in cells[c]["methods"]})
    short = "".join(
        f"<tr><td>largest shortfall under its own w, {esc(m)}</td>"
        + "".join(
            f"<td>{_cell(cells[c]['methods'].get(m, {}).get('largest_shortfall'), 'iqm', 4)}</td>"
            for c in order
        )
        + "</tr>"
        for m in methods
    )
    return (
        f"<table><tr><th>policy</th>{head}</tr>{rows}<tr><td>noise floor of mu_E</td>{floor}</tr>{short}"
        "</table>"
    )


def write_grid_report(summary: dict[str, Any], out: Path) -> None:
    """``index.html`` of a grid: the curve (one numeric key), the IQM tables and every cell's statistics."""
    esc = html.escape
    cells = summary["cells"]
    curve = ""
    if _curve_axis(summary) is not None:
        plot_curve(summary, out / "curve.png")
        image = base64.b64encode((out / "curve.png").read_bytes()).decode()
        metrics = ("success_rate", "violation_rate")
        findings = [curve_finding(summary, m) for m in metrics] + [peers_finding(summary, m) for m in metrics]
        finding = " ".join(filter(None, findings))
        curve = f"<p><b>{esc(finding)}</b></p><img alt='curve' src='data:image/png;base64,{image}'>"
    tables = "".join(
        f"<h3>{esc(METRICS[m])}, IQM over seeds (95% CI)</h3>{_curve_table(summary, m)}"
        for m in ("success_rate", "violation_rate", "reached_and_kept_rate")
        if any(_metrics(c).get(m) for c in cells.values())
    )
    failed = "".join(
        f"<li>{esc(name)}, seed {esc(s)}: {esc(e)}</li>"
        for name, cell in cells.items()
        for s, e in cell["failed"].items()
    )
    each = "".join(
        f"<h3>{esc(name)}: {cell['finished']} of {len(cell['seeds'])} seeds</h3>{_stats_table(cell)}"
        for name, cell in cells.items()
    )
    axes = ", ".join(f"{key} in {{{', '.join(values)}}}" for key, values in summary["grid"].items())
    write_text(
        out / "index.html",
        f"""{html_head("Grid sweep report")}
<h1>Grid over {esc(axes)}, seeds {esc(", ".join(map(str, summary["seeds"])))}</h1>
<p>Each cell is the experiment with its grid values set, run for every seed; within a seed the cells share
one expert and one task-only agent. Per policy and cell, across finished seeds: the interquartile mean (IQM,
<code>trim_mean(x, 0.25)</code>) with a 95% percentile-bootstrap interval over seeds.</p>
{curve}{tables}
<h2>Failed seeds</h2><ul>{failed or "<li>none</li>"}</ul>
<h2>Every cell</h2>{each}
</body></html>
""",
    )
