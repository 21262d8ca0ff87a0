"""The layout of ``runs/<name>/``: where every artifact of a run lies."""

from dataclasses import dataclass
from pathlib import Path

#: The file name of an apprentice's SB3 model inside its iteration folder.
APPRENTICE_MODEL = "apprentice.zip"
#: The episodes mu^(i) was estimated from. Iteration 0's (the random policy's) start the replay buffer of
#: apprentices trained from scratch; an apprentice's own are its scores where evaluate does not roll it out.
MU_EPISODES = "mu_episodes.npz"


#: The yardstick agent's name where a method's would be (``transfer/<name>/<env>/``, its results'
#: ``method``): the agent ``irl transfer`` trains on the true reward.
TRUE_REWARD_AGENT = "true-reward"
#: The yardstick of the same-learner adversarial methods (``peers/<name>/``): [apprentice]'s learner on the
#: true reward, for as many env steps as they take.
SAME_LEARNER_YARDSTICK = "true-reward-her"
#: The same-learner AIRL, whose discriminator's g is a state-only reward that ``irl transfer`` trains on.
AIRL_SAME_LEARNER = "airl-her"
#: A same-learner method's discriminator (imitation's reward network's state), beside its model.
DISCRIMINATOR = "discriminator.pt"
#: The transfer agent trained on an env's own task reward, the start of every fine-tune there.
TASK_ONLY_AGENT = "task-only"
#: Where a transfer agent starts: from scratch, or from its env's task-only agent (a fine-tune).
SCRATCH, FINE_TUNED = "scratch", "task-only"


def budget_folder(budget: int | str) -> str:
    """The folder of ``peers/<method>/`` that holds what it had learned after ``budget`` env steps."""
    return f"budget_{budget}"


def transfer_agent_name(method: str, start: str = SCRATCH) -> str:
    """A transfer agent's name: its folder under ``transfer/``, its seed's label, its row in a sweep."""
    return method if start == SCRATCH else f"fine-tuned/{method}"


@dataclass(frozen=True)
class RunPaths:
    root: Path

    @property
    def config(self) -> Path:
        return self.root / "config.toml"

    def params(self, stage: str) -> Path:
        return self.root / "params" / f"{stage}.toml"

    def stamp(self, stage: str) -> Path:
        """Content digests of what ``stage`` last ran from and wrote (see :mod:`irl.pipeline.freshness`)."""
        return self.root / "stamps" / f"{stage.replace(' ', '-')}.json"

    @property
    def expert_model(self) -> Path:
        return self.root / "expert" / "model.zip"

    @property
    def expert_metrics(self) -> Path:
        return self.root / "expert" / "metrics.json"

    @property
    def expert_episodes(self) -> Path:
        """The expert's evaluation episodes, on the evaluation seeds: evaluate's expert row reads them."""
        return self.root / "expert" / "evaluation_episodes.npz"

    @property
    def task_only_model(self) -> Path:
        return self.root / "task_only" / "model.zip"

    @property
    def task_only_metrics(self) -> Path:
        return self.root / "task_only" / "metrics.json"

    @property
    def demos(self) -> Path:
        return self.root / "demos.npz"

    @property
    def bc_policy(self) -> Path:
        return self.root / "bc" / "policy.npz"

    @property
    def bc_metrics(self) -> Path:
        return self.root / "bc" / "metrics.json"

    @property
    def transfer_dir(self) -> Path:
        return self.root / "transfer"

    def transfer_agent(self, method: str, env_id: str) -> Path:
        return self.transfer_dir / method / env_id

    @property
    def transfer_results(self) -> Path:
        return self.transfer_dir / "results.json"

    @property
    def peers_dir(self) -> Path:
        return self.root / "peers"

    def peer(self, method: str) -> Path:
        return self.peers_dir / method

    def airl_discriminator(self) -> Path | None:
        """The discriminator the same-learner AIRL kept (None before `irl peers` trained it)."""
        kept = sorted(self.peer(AIRL_SAME_LEARNER).glob(f"{budget_folder('*')}/{DISCRIMINATOR}"))
        return kept[-1] if kept else None

    @property
    def peers_results(self) -> Path:
        return self.peers_dir / "results.json"

    @property
    def expert_features(self) -> Path:
        return self.root / "expert_features.json"

    def method_dir(self, method: str) -> Path:
        return self.root / "irl" / method

    def history(self, method: str) -> Path:
        return self.method_dir(method) / "history.json"

    def iteration_dir(self, method: str, index: int) -> Path:
        return self.method_dir(method) / f"iter_{index:03d}"

    def apprentice_model(self, method: str, index: int) -> Path:
        return self.iteration_dir(method, index) / APPRENTICE_MODEL

    def mu_episodes(self, method: str, index: int) -> Path:
        return self.iteration_dir(method, index) / MU_EPISODES

    def method_inputs(self, method: str) -> Path:
        """Digests of the inputs the finished iterations of ``method`` were computed from."""
        return self.method_dir(method) / "inputs.json"

    @property
    def irl_summary(self) -> Path:
        return self.root / "irl" / "summary.json"

    @property
    def evaluation(self) -> Path:
        return self.root / "evaluation.json"

    @property
    def evaluation_paths(self) -> Path:
        return self.root / "evaluation_paths.npz"

    @property
    def report_dir(self) -> Path:
        return self.root / "report"
