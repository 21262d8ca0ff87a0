"""The report's text: the comparison table, the IRL summary lines, Markdown and self-contained HTML."""

import base64
import html
import importlib.metadata
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from irl.pipeline.schemas import EvaluationRecord, HistoryRecord
from irl.report.shortfall import COLUMNS as SHORTFALL_COLUMNS
from irl.report.shortfall import NOTE as SHORTFALL_NOTE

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


def rate_cell(rate: float | None, ci: list[float] | None) -> str:
    """A rate with its 95% interval, as every table of the report shows one ("n/a" where unrecorded)."""
    if rate is None or ci is None:
        return "n/a"
    lo, hi = ci
    return f"{rate:.3f} ({lo:.3f}-{hi:.3f})"


def columns(evaluation: EvaluationRecord) -> tuple[str, ...]:
    """The table's columns: the style's only in a style run."""
    style = evaluation.style
    if style == "none":
        return COLUMNS
    extra: tuple[str, ...] = ("violation (95% CI)", "reached, style kept (95% CI)", "violating steps")
    extra += ("min clearance (m)",) if style == "avoid" else ()
    return COLUMNS[:3] + extra + COLUMNS[3:]


#: Marks an apprentice scored on the episodes of its mu estimate instead of the evaluation episodes.
MU_MARK = " †"
#: Marks the expert row of imported demonstrations: their own scores, there being no expert to play.
DEMOS_MARK = " (demonstrations)"


def evaluation_lead(evaluation: EvaluationRecord) -> str:
    """What the main table's scores were measured on."""
    lead = (
        f"True-task evaluation over {evaluation.episodes} deterministic episodes per policy on seeds "
        "disjoint from training; success = end-effector within 5 cm of the goal at the last step. "
        "Normalised scores are (score - random) / (expert - random)."
    )
    if evaluation.policies["expert"].scored_on == "demonstrations":
        lead += (
            " The demonstrations were imported ([demos] source): the expert row holds their own scores, "
            "computed from their states, and there is no expert to play the evaluation episodes."
        )
    if any(entry.scored_on == "mu" for entry in evaluation.policies.values()):
        lead += (
            f" {MU_MARK.strip()} An apprentice in no mixture is scored on the episodes the loop estimated "
            "its mu from (the learn stage's mu seeds, fewer episodes, also disjoint from training): only the "
            'per-iteration figures use it (`[evaluate] apprentices = "all"` rolls it out too).'
        )
    return lead


def table_rows(evaluation: EvaluationRecord) -> list[list[str]]:
    """One row of formatted cells per policy, in the order expert, random, apprentices, mixtures."""
    rows = []
    for name, entry in evaluation.policies.items():
        rlo, rhi = entry.return_ci95
        style = []
        if (kept := entry.style) is not None:
            style = [
                rate_cell(kept.violation_rate, kept.violation_ci95),
                rate_cell(kept.reached_and_kept_rate, kept.reached_and_kept_ci95),
                f"{kept.mean_violating_steps:.2f}",
            ]
            if kept.min_clearance is not None:
                style.append(f"{kept.min_clearance:.3f}")
        rows.append(
            [
                name + {"mu": MU_MARK, "demonstrations": DEMOS_MARK}.get(entry.scored_on, ""),
                rate_cell(entry.success_rate, entry.success_ci95),
                f"{entry.mean_return:.2f} ({rlo:.2f} to {rhi:.2f})",
                *style,
                _fmt(entry.normalised_success_rate),
                _fmt(entry.normalised_mean_return),
                f"{entry.mu_distance:.4f}",
                str(entry.train_env_steps),
            ]
        )
    return rows


def markdown_table(rows: list[list[str]], header: tuple[str, ...] = COLUMNS) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def html_table(rows: list[list[str]], header: tuple[str, ...]) -> str:
    esc = html.escape
    head = "".join(f"<th>{esc(c)}</th>" for c in header)
    body = "".join("<tr>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def style_finding(evaluation: EvaluationRecord, methods: list[str]) -> str | None:
    """One sentence with the numbers of a style run: task-only agent, expert, each method's mixture."""
    style = evaluation.style
    if style == "none":
        return None
    policies = evaluation.policies
    broken = "enters the zone" if style == "avoid" else "breaks the top-down approach"

    def rate(name: str) -> str:
        kept = policies[name].style
        assert kept is not None, "a style run scores every policy's style"
        lo, hi = kept.violation_ci95
        return f"{100 * kept.violation_rate:.0f}% (95% CI {100 * lo:.0f}-{100 * hi:.0f}%)"

    mixtures = ", ".join(
        f"the {m} mixture in {rate(f'{m}/mixture')} with success {policies[f'{m}/mixture'].success_rate:.2f}"
        for m in methods
    )
    return (
        f"The task-only agent {broken} in {rate('task-only')} of episodes "
        f"(success {policies['task-only'].success_rate:.2f}), the expert in {rate('expert')}"
        f"{', ' + mixtures if mixtures else ''}."
    )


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
    "hull). The mixture uses the apprentices pi^(1..n) only, so ||mu_E - mu_mix|| can exceed the final t. "
    "MWAL's t is the largest gap of one component between mu_E and the uniform mixture of its apprentices "
    "(its output), the most a reward on its simplex of paired features phi, 1 - phi can tell them apart by."
)


def summary_lines(histories: dict[str, HistoryRecord]) -> list[str]:
    """One line per method: why it stopped, the final margin, the mixture and what it cost."""
    if not histories:
        return ["No IRL method in this run ([irl] methods = []): the baselines alone."]
    lines = []
    for method, h in histories.items():
        mix = h.mixture
        lam = ", ".join(f"pi{i}: {v:.3f}" for i, v in zip(mix.indices, mix.lam, strict=True))
        noise = (
            " (below the noise floor of mu_E: not distinguishable from convergence)"
            if h.final_t_below_noise_floor
            else ""
        )
        last = next(
            (it.reward_vs_true for it in reversed(h.iterations) if it.reward_vs_true is not None), None
        )
        versus = (
            ""
            if last is None
            else f"; the last w against the true w*: cosine {last['cosine']:.3f}, EPIC {last['epic']:.3f}"
        )
        lines.append(
            f"{method}: stopped by {h.stop_reason} after {len(h.iterations) - 1} apprentice(s), "
            f"final t = {h.final_t:.4f} over pi^(0..n){noise}; mixture over {mix.over}, "
            f"lambda = [{lam}], ||mu_E - mu_mix|| = "
            f"{mix.distance_to_expert:.4f} ({100 * mix.relative_distance:.1f}% of ||mu_E||); "
            f"{h.apprentice_env_steps} apprentice env steps, {h.wall_s:.0f} s{versus}"
        )
    return lines


#: What the "Baselines and transfer" section says before its table.
BASELINES_NOTE = (
    "Behaviour cloning (BC) copies the demonstrations' actions; each IRL method's reward (by default the "
    "mean of the unit w's its apprentices were trained on, see [transfer] reward) trains a fresh agent "
    "([transfer] algo with [apprentice]'s learner, see Learners) from scratch in each env of [transfer] "
    "envs (`make transfer`), and the true reward trains one more the same way: the yardstick, where a "
    "failure is the learner's, not a recovered reward's. GAIL "
    "and AIRL (imitation 1.0.1, PPO generator by default; `make peers`) learn from the same "
    "demonstrations, a row per [peers] budget, their cost the generator's env steps and seconds; GAIL "
    "and AIRL (same learner) are their rewards over phi on the apprentices' learner, relabelled by HER, "
    "beside that learner on the true reward (their yardstick). Rates "
    "with Wilson 95% intervals; under a [demos] goal_region, goals inside it (seen in the demonstrations) "
    "and outside (unseen) apart."
)


def _baselines_markdown(baselines) -> list[str]:  # noqa: ANN001
    if baselines is None:
        return []
    header, rows, finding = baselines
    return [
        "## Baselines and transfer",
        *([finding] if finding else []),
        BASELINES_NOTE,
        markdown_table(rows, header),
    ]


def _baselines_html(baselines) -> str:  # noqa: ANN001
    if baselines is None:
        return ""
    esc = html.escape
    header, rows, finding = baselines
    lead = f"<p><b>{esc(finding)}</b></p>" if finding else ""
    return f"<h2>Baselines and transfer</h2>{lead}<p>{esc(BASELINES_NOTE)}</p>{html_table(rows, header)}"


CLIPS_NOTE = (
    "Each policy replays its first evaluation episodes (same reset seeds; for a mixture, the apprentice "
    "the evaluation drew), filmed by PyBullet's Tiny renderer; the green ball is the goal."
)


def _rl_step_markdown(rl_step) -> list[str]:  # noqa: ANN001
    """The apprentices under their own w: the sentence, the note, the table (nothing without rows)."""
    if not rl_step or not rl_step[0]:
        return []
    rows, finding = rl_step
    return [*([finding] if finding else []), SHORTFALL_NOTE, markdown_table(rows, SHORTFALL_COLUMNS)]


def _rl_step_html(rl_step) -> str:  # noqa: ANN001
    if not rl_step or not rl_step[0]:
        return ""
    rows, finding = rl_step
    lead = f"<p><b>{html.escape(finding)}</b></p>" if finding else ""
    return f"{lead}<p>{html.escape(SHORTFALL_NOTE)}</p>{html_table(rows, SHORTFALL_COLUMNS)}"


LEARNERS_NOTE = (
    "The learner that trained each stage's agents, as its stamp records it: runs are comparable where "
    "these agree."
)


def _learners_html(learners: list[str]) -> str:
    if not learners:
        return ""
    items = "".join(f"<li>{html.escape(line)}</li>" for line in learners)
    return f"<h2>Learners</h2><p>{html.escape(LEARNERS_NOTE)}</p><ul>{items}</ul>"


@dataclass(frozen=True)
class ReportContent:
    """What the report's Markdown and HTML both show: the main table's rows, the IRL summary lines, the
    figures and clips (file name -> title), the configuration and library versions, and the optional
    parts: the style finding, the baselines (columns, rows, finding) and the RL step (rows, finding)."""

    rows: list[list[str]]
    summary: list[str]
    figures: dict[str, str]
    config_text: str
    versions: dict[str, str]
    evaluation: EvaluationRecord
    finding: str | None = None
    baselines: Any = None
    clips: dict[str, str] = field(default_factory=dict)
    rl_step: Any = None
    learners: list[str] = field(default_factory=list)


def markdown_document(content: ReportContent) -> str:
    c = content
    parts = [
        "# Apprenticeship learning report",
        *([c.finding] if c.finding else []),
        evaluation_lead(c.evaluation),
        markdown_table(c.rows, columns(c.evaluation)),
        *_baselines_markdown(c.baselines),
        "## IRL runs",
        BOUNDS_NOTE,
        *[f"- {line}" for line in c.summary],
        *_rl_step_markdown(c.rl_step),
        *(
            ["## Learners", LEARNERS_NOTE, "\n".join(f"- {line}" for line in c.learners)]
            if c.learners
            else []
        ),
        "## Figures",
        *[f"### {title}\n\n![{title}]({name})" for name, title in c.figures.items()],
        *(["## Rollout clips", CLIPS_NOTE] if c.clips else []),
        *[f"### {title}\n\n![{title}]({name})" for name, title in c.clips.items()],
        "## Configuration",
        f"```toml\n{c.config_text}```",
        "## Library versions",
        *[f"- {k} {v}" for k, v in c.versions.items()],
    ]
    return "\n\n".join(parts) + "\n"


def html_document(content: ReportContent, out: Path) -> str:
    """The self-contained ``index.html``: figures and clips of ``out`` embedded."""
    c = content
    esc = html.escape
    lead = f"<p><b>{esc(c.finding)}</b></p>" if c.finding else ""
    images = "".join(
        f"<h3>{esc(title)}</h3><img alt='{esc(title)}' src='data:image/png;base64,"
        f"{base64.b64encode((out / name).read_bytes()).decode()}'>"
        for name, title in c.figures.items()
    )
    films = "".join(
        f"<figure style='display:inline-block'><img alt='{esc(title)}' src='data:image/gif;base64,"
        f"{base64.b64encode((out / name).read_bytes()).decode()}'>"
        f"<figcaption>{esc(title)}</figcaption></figure>"
        for name, title in c.clips.items()
    )
    films = f"<h2>Rollout clips</h2><p>{esc(CLIPS_NOTE)}</p>{films}" if films else ""
    return f"""{html_head("Apprenticeship learning report")}
<h1>Apprenticeship learning report</h1>{lead}
<p>{esc(evaluation_lead(c.evaluation))}</p>
{html_table(c.rows, columns(c.evaluation))}
{_baselines_html(c.baselines)}
<h2>IRL runs</h2><p>{esc(BOUNDS_NOTE)}</p><ul>{"".join(f"<li>{esc(s)}</li>" for s in c.summary)}</ul>
{_rl_step_html(c.rl_step)}
{_learners_html(c.learners)}
<h2>Figures</h2>{images}
{films}
<h2>Configuration</h2><pre>{esc(c.config_text)}</pre>
<h2>Library versions</h2><ul>{"".join(f"<li>{esc(k)} {esc(v)}</li>" for k, v in c.versions.items())}</ul>
</body></html>
"""
