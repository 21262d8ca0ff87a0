"""The report's "Baselines and transfer" section: behaviour cloning, each method's mixture, GAIL and AIRL
(imitation, after `irl peers`) and the agents each recovered reward trained from scratch, side by side, in
every env and on seen and unseen goals, with the agent the true reward trained the same way as the
yardstick."""

from irl.pipeline.rundir import (
    FINE_TUNED,
    SAME_LEARNER_YARDSTICK,
    SCRATCH,
    TASK_ONLY_AGENT,
    TRUE_REWARD_AGENT,
)
from irl.pipeline.schemas import EvaluationRecord, PeerResults, Scores, TransferResults
from irl.report.document import rate_cell

BC_CANNOT_ACT = "cannot act: its actions are end-effector displacements, this env takes 7 joint-angle steps"


#: How the report names the adversarial learners: imitation's, and the same rewards on the apprentices'
#: learner.
PEER_LABELS = {
    "gail": "GAIL (imitation)",
    "airl": "AIRL (imitation)",
    "gail-her": "GAIL (same learner)",
    "airl-her": "AIRL (same learner)",
    SAME_LEARNER_YARDSTICK: "true reward -> the apprentices' learner (same-learner yardstick)",
}


def _fine_tuned(agent: Scores) -> bool:
    return (agent.start or SCRATCH) != SCRATCH  # records before fine-tuning existed have no start


def _agent_label(agent: Scores) -> str:
    method, tuned = agent.method, _fine_tuned(agent)
    if agent.given:
        return f"your agent {agent.given} (transfer.fine_tune_from) as it is: the fine-tunes' start"
    if method == TASK_ONLY_AGENT:
        return "task reward -> fresh agent (task-only, the fine-tunes' start)"
    target = "task-only agent fine-tuned" if tuned else "fresh agent"
    if method == TRUE_REWARD_AGENT:
        return f"true reward -> {target} (yardstick)"
    return f"{method} reward -> {target}"


def _agent_cost(agent: Scores) -> str:
    if agent.given:
        return "trained elsewhere"
    more = " more" if _fine_tuned(agent) else ""
    return f"{agent.timesteps} env steps{more}"


def _cells(entry: Scores, style: bool) -> list[str]:
    cells = [rate_cell(entry.success_rate, entry.success_ci95)]
    if style:
        kept = entry.style
        cells.append("n/a" if kept is None else rate_cell(kept.violation_rate, kept.violation_ci95))
        cells.append(
            "n/a" if kept is None else rate_cell(kept.reached_and_kept_rate, kept.reached_and_kept_ci95)
        )
    return cells


def _goal_rows(label: str, env: str, entry: Scores, cost: str, style: bool) -> list[list[str]]:
    """One row over every goal, or (under a goal region) one for seen and one for unseen goals."""
    if not entry.goals:
        return [[label, env, "all", *_cells(entry, style), cost]]
    return [[label, env, part, *_cells(part_entry, style), cost] for part, part_entry in entry.goals.items()]


def _cost(entry: Scores) -> str:
    if entry.kind == "replay":
        return "no training: the nearest-goal demonstration's actions"
    if entry.kind == "bc":
        return f"no env step ({entry.train_epochs} epochs, {entry.train_wall_s:.1f} s)"
    return f"{entry.train_env_steps} env steps"


def baseline_columns(style: bool) -> tuple[str, ...]:
    return (
        "policy",
        "env",
        "goals",
        "success (95% CI)",
        *(("violation (95% CI)", "reached, style kept (95% CI)") if style else ()),
        "training cost",
    )


def _peer_label(peers: PeerResults, agent: Scores) -> str:
    if agent.method == TRUE_REWARD_AGENT:
        return f"true reward -> {peers.generator.upper()} (peers' yardstick)"
    return PEER_LABELS[agent.method]


def _peer_cost(agent: Scores) -> str:
    return f"{agent.train_env_steps} env steps ({agent.train_wall_s:.0f} s)"


def baseline_rows(
    evaluation: EvaluationRecord,
    transfer: TransferResults | None,
    methods: list[str],
    env_id: str,
    peers: PeerResults | None = None,
) -> list[list[str]]:
    """Expert, BC, task-only agent, each mixture, GAIL and AIRL at each budget (the run's env), then each
    transferred agent."""
    style = evaluation.style_run
    policies = evaluation.policies
    names = ["expert", "bc", "replay", "task-only", *(f"{m}/mixture" for m in methods)]
    rows = []
    for name in names:
        if name in policies:
            rows += _goal_rows(name, env_id, policies[name], _cost(policies[name]), style)
    if peers is not None:
        for agent in peers.agents:
            rows += _goal_rows(_peer_label(peers, agent), env_id, agent, _peer_cost(agent), style)
    if transfer is None:
        return rows
    for env in transfer.envs:
        label = _env_label(transfer, env)
        as_they_are = transfer.as_they_are.get(env, {})
        for name in [n for n in (*names, *(f"{m}/closest" for m in methods)) if n in as_they_are]:
            entry = as_they_are[name]
            rows += _goal_rows(f"{name} (as it is)", label, entry, _cost(policies.get(name, entry)), style)
        if env != env_id and "bc" in policies and "bc" not in as_they_are:
            rows.append(
                [
                    "bc",
                    label,
                    "all",
                    BC_CANNOT_ACT if "Joints" in env else "not evaluated",
                    *([""] * (2 * style)),
                    "",
                ]
            )
        for agent in (a for a in transfer.agents if a.env_id == env):
            rows += _goal_rows(_agent_label(agent), label, agent, _agent_cost(agent), style)
    return rows


def _env_label(transfer: TransferResults, env: str) -> str:
    """A transfer env's name, with its drawn starts where ``[transfer] start_box`` set them."""
    if not transfer.start_box:
        return env
    low, high = transfer.start_box
    return f"{env}, starts drawn in {low}-{high}"


def _rate(entry: Scores) -> str:
    lo, hi = entry.success_ci95
    text = f"{entry.success_rate:.2f} ({lo:.2f}-{hi:.2f})"
    if entry.style is not None:
        text += f" / {entry.style.violation_rate:.2f}"
    return text


def _peers_clause(peers: PeerResults) -> str:
    """GAIL and AIRL at each budget, then their learners on the true reward."""

    def trained(yardstick: bool) -> str:
        return ", ".join(
            f"{_peer_label(peers, a)} {_rate(a)} after {a.train_env_steps} env steps"
            for a in peers.agents
            if (a.method in (TRUE_REWARD_AGENT, SAME_LEARNER_YARDSTICK)) == yardstick
        )

    leads = {
        False: "adversarial imitation on the same demonstrations",
        True: "their learners on the true reward",
    }
    return "".join(f"; {lead}: {part}" for yardstick, lead in leads.items() if (part := trained(yardstick)))


def _transfer_clause(transfer: TransferResults, methods: list[str]) -> str:
    """The run's policies as they are under drawn starts, the recovered rewards' agents, the yardstick,
    and the fine-tunes with their start."""

    def agents(true_reward: bool, start: str = SCRATCH) -> str:
        return ", ".join(
            ("" if true_reward else f"{a.method} ")
            + f"in {a.env_id} {_rate(a)}"
            + (f" (unseen goals {_rate(a.goals['unseen'])})" if "unseen" in a.goals else "")
            for a in transfer.agents
            if (a.method == TRUE_REWARD_AGENT) == true_reward
            and a.method != TASK_ONLY_AGENT
            and (a.start or SCRATCH) == start
        )

    text = ""
    for env, scored in transfer.as_they_are.items():
        kept = [n for n in ("bc", *(f"{m}/mixture" for m in methods)) if n in scored]
        text += f"; with starts drawn in the box, in {env}, as they are: " + ", ".join(
            f"{name} {_rate(scored[name])}" for name in kept
        )
    if part := agents(False):
        text += "; fresh agents trained from scratch on the recovered rewards: " + part
        if any("Joints" in env for env in transfer.envs):
            text += ", where BC cannot act at all"
    if part := agents(True):
        text += "; the same learner on the true reward: " + part
    if transfer.fine_tune:
        sources = ", ".join(
            f"in {a.env_id} {_rate(a)}" for a in transfer.agents if a.method == TASK_ONLY_AGENT
        )
        start = "the given agent" if transfer.fine_tune_from else "each env's task-only agent"
        text += f"; {start} ({sources}) fine-tuned on the recovered rewards: "
        text += agents(False, FINE_TUNED) + ", on the true reward: " + agents(True, FINE_TUNED)
    return text


def baseline_finding(
    evaluation: EvaluationRecord,
    transfer: TransferResults | None,
    methods: list[str],
    env_id: str,
    peers: PeerResults | None = None,
) -> str | None:
    """One sentence with the numbers: BC against the mixtures, and what the recovered rewards trained."""
    policies = evaluation.policies
    if "bc" not in policies:
        return None
    mixtures = ", ".join(
        f"{m} {_rate(policies[f'{m}/mixture'])}" for m in methods if f"{m}/mixture" in policies
    )
    measure = "Success / style violation" if policies["bc"].style is not None else "Success"
    text = f"{measure} in {env_id}: behaviour cloning {_rate(policies['bc'])}"
    if mixtures:
        text += f", the IRL mixtures {mixtures}"
    if "unseen" in policies["bc"].goals:
        text += f"; on unseen goals BC {_rate(policies['bc'].goals['unseen'])}"
    if peers is not None and peers.agents:
        text += _peers_clause(peers)
    if transfer is not None:
        text += _transfer_clause(transfer, methods)
    return text + "."
