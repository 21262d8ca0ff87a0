"""The report stage: tables and figures built only from the run's files, never by retraining."""

from pathlib import Path

import numpy as np

from common.files import write_text
from features.maps import REACH_THRESHOLD
from irl.config import Config
from irl.pipeline.freshness import read_record
from irl.pipeline.history import load_history, transfer_weights
from irl.pipeline.job import StageJob
from irl.pipeline.records import load_evaluation, load_peer_results, load_transfer_results
from irl.pipeline.rundir import RunPaths
from irl.pipeline.schemas import EvaluationRecord, HistoryRecord
from irl.pipeline.wiring import feature_map_of, true_weights
from irl.report.baselines import baseline_columns, baseline_finding, baseline_rows
from irl.report.clips import write_clips
from irl.report.document import (
    ReportContent,
    html_document,
    markdown_document,
    style_finding,
    summary_lines,
    table_rows,
    versions,
)
from irl.report.figures import (
    chosen_policies,
    plot_distance_and_success,
    plot_margins,
    plot_mu_components,
    plot_paths,
    plot_reward_vs_true,
    plot_style_per_iteration,
    plot_weights,
)
from irl.report.reward_maps import plot_reward_map
from irl.report.shortfall import plot_shortfall, shortfall_finding, shortfall_rows


def run_report(job: StageJob) -> None:
    """Write ``report/index.html``, ``report/report.md``, the PNG figures and the clips from the run's
    files."""
    config, paths, log = job.config, job.paths, job.log
    methods = list(config.irl.methods)
    out = paths.report_dir
    evaluation = load_evaluation(paths.evaluation)
    histories = {m: load_history(paths.history(m), m) for m in methods}
    figures = draw_figures(job, histories, evaluation)
    clips = write_clips(config, paths, histories, log)
    rows = table_rows(evaluation)
    summary = summary_lines(histories)
    rl_step = (shortfall_rows(histories), shortfall_finding(histories))
    finding = style_finding(evaluation, methods)
    transfer, peers = load_transfer_results(paths), load_peer_results(paths)
    style_run = evaluation.style_run
    baselines = (
        baseline_columns(style_run),
        baseline_rows(evaluation, transfer, methods, config.run.env_id, peers),
        baseline_finding(evaluation, transfer, methods, config.run.env_id, peers),
    )
    content = ReportContent(
        rows,
        summary,
        figures,
        paths.config.read_text(encoding="utf-8"),
        versions(),
        evaluation,
        finding,
        baselines,
        clips,
        rl_step,
        learner_lines(config, paths),
    )
    write_text(out / "report.md", markdown_document(content))
    write_text(out / "index.html", html_document(content, out))
    for stale in [*out.glob("clip_*.gif"), *out.glob("*.png")]:
        if stale.name not in figures and stale.name not in clips:  # from an earlier report of other settings
            stale.unlink()
    log(f"report: {out / 'index.html'}")


def learner_lines(config: Config, paths: RunPaths) -> list[str]:
    """One line per stage that trains RL agents and has run: the learner its stamp names."""
    names = ["expert", "task-only", *(f"learn {m}" for m in config.irl.methods), "transfer"]
    lines = []
    for name in names:
        record = read_record(paths.stamp(name))
        if record is None:
            continue
        if name == "expert" and config.expert.algo == "scripted":
            lines.append("expert: the scripted controller (no training)")
        elif name == "task-only" and not config.run_style.active:
            continue  # the expert is the task-only agent
        else:
            lines.append(
                f"{name}: {record.get('learner', 'not recorded (stamped before learners were named)')}"
            )
    return lines


def draw_figures(
    job: StageJob, histories: dict[str, HistoryRecord], evaluation: EvaluationRecord
) -> dict[str, str]:
    """Every figure of the report but the clips: the loop's, the style's, the paths, the reward maps."""
    config, paths = job.config, job.paths
    out, style = paths.report_dir, config.run_style
    figures = draw_loop_figures(histories, evaluation, out) if histories else {}
    figures["paths.png"] = "End-effector paths of the expert and the chosen apprentices"
    if style.active and histories:
        figures["style.png"] = f"Style ({style.name}) violations and true success of each apprentice"
        figures["reward_vs_true.png"] = "The learned reward against the true one (w*): cosine and EPIC"
        plot_style_per_iteration(histories, evaluation, out / "style.png")
        plot_reward_vs_true(histories, out / "reward_vs_true.png")
    shown = chosen_policies(histories)
    if style.active:
        shown.insert(1, "task-only")
    plot_paths(
        paths.evaluation_paths, shown, config.report.path_episodes, REACH_THRESHOLD, out / "paths.png", style
    )
    figures.update(draw_reward_maps(job, histories))
    return figures


def draw_loop_figures(
    histories: dict[str, HistoryRecord], evaluation: EvaluationRecord, out: Path
) -> dict[str, str]:
    """The IRL loop's figures, per iteration of every method (margins, distances, weights, mu
    components): file name -> title."""
    figures = {
        "margins.png": "Margin t per iteration, every method, with the Monte-Carlo noise floor of mu_E",
        "distance_success.png": "||mu_i - mu_E|| and true success per iteration",
        "weights.png": "Learned reward weights w per iteration, by feature component",
        "mu_components.png": "mu_E against each method's mixture, per feature component",
        "shortfall.png": "Each apprentice's shortfall against the expert under its own w (the RL step)",
    }
    plot_margins(histories, out / "margins.png")
    plot_distance_and_success(histories, evaluation, out / "distance_success.png")
    plot_weights(histories, out / "weights.png")
    plot_mu_components(histories, evaluation, out / "mu_components.png")
    plot_shortfall(histories, out / "shortfall.png")
    return figures


def draw_reward_maps(job: StageJob, histories: dict[str, HistoryRecord]) -> dict[str, str]:
    """Per method the heat map of its recovered reward, the w that ``irl transfer`` trains on
    (``[transfer] reward``), and in a style run that of w*: file name -> title."""
    config, paths = job.config, job.paths
    rule = config.transfer.reward
    with np.load(paths.evaluation_paths) as data:
        expert_paths = (data["expert/achieved_goal"], data["expert/desired_goal"])
    feature_map, style = feature_map_of(config), config.run_style
    rewards = {
        f"reward_{m}.png": (f"{m}: the recovered reward ({rule} w)", transfer_weights(h, rule)[1])
        for m, h in histories.items()
    }
    if style.active:
        rewards["reward_true.png"] = (f"The true reward w* ({style.name})", true_weights(config)[0])
    for name, (title, w) in rewards.items():
        plot_reward_map(feature_map, w, title, expert_paths, style, paths.report_dir / name)
    return {name: f"Reward heat map, {title}" for name, (title, _) in rewards.items()}
