"""The ``irl`` command: one subcommand per pipeline stage, errors as one line and exit code 2."""

import argparse
import sys
import traceback
from collections.abc import Callable
from pathlib import Path

from irl.errors import UserError
from irl.loop import METHODS

EXIT_OK, EXIT_UNEXPECTED, EXIT_USER = 0, 1, 2


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _parser() -> argparse.ArgumentParser:
    from irl.config import describe_keys

    parser = argparse.ArgumentParser(
        prog="irl",
        description="Apprenticeship learning via inverse RL (Abbeel & Ng 2004) on panda-gym's Panda arm.",
        epilog="config keys (set in the TOML file or with --set section.key=value):\n" + describe_keys(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--config", type=Path, help="experiment TOML (default: the run's stored config.toml)")
    common.add_argument("--run-dir", type=Path, help="run folder (default: runs/<config file name>)")
    common.add_argument("--force", action="store_true", help="rerun the stage even if it is up to date")
    common.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override one config value, e.g. --set expert.algo=ddpg (repeatable)",
    )
    common.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = parser.add_subparsers(dest="stage", required=True, metavar="STAGE")
    helps = {
        "expert": "train (or script) the expert and score it",
        "demos": "roll the expert out into demos.npz",
        "features": "compute mu_E into expert_features.json",
        "learn": "run the IRL loop of one method",
        "evaluate": "score every policy on the true task",
        "report": "write report/index.html, report.md and figures",
        "pipeline": "run every stage in order, skipping those up to date",
        "configure": "only resolve the config and record it in the run folder",
        "bench": "benchmark rollouts, expert training and the IRL loop; print a table, write JSON",
        "status": "say which stages are up to date, stale or missing",
    }
    commands = {name: sub.add_parser(name, parents=[common], help=text) for name, text in helps.items()}
    commands["expert"].add_argument(
        "--algo", choices=("td3", "ddpg", "scripted"), help="= --set expert.algo="
    )
    commands["demos"].add_argument("--episodes", type=int, help="= --set demos.episodes=")
    commands["learn"].add_argument("--method", choices=METHODS, help="default: every method in [irl].methods")
    commands["bench"].add_argument(
        "--quick", action="store_true", help="tiny budgets on a throw-away smoke run"
    )
    commands["bench"].add_argument(
        "--out", type=Path, default=Path("runs/bench.json"), help="JSON output file"
    )
    return parser


def _shortcut_overrides(args: argparse.Namespace) -> list[str]:
    extra = []
    if getattr(args, "algo", None):
        extra.append(f"expert.algo={args.algo!r}".replace("'", '"'))
    if getattr(args, "episodes", None) is not None:
        extra.append(f"demos.episodes={args.episodes}")
    return extra


def _run_dir(args: argparse.Namespace) -> Path:
    if args.run_dir is not None:
        return args.run_dir
    if args.config is not None:
        return Path("runs") / args.config.stem
    raise UserError("pass --run-dir DIR (or --config CONFIG to use runs/<config name>)")


def run(args: argparse.Namespace) -> None:
    from irl import report, scoring, stages
    from irl.rundir import prepare_run

    if args.stage == "bench":
        from irl.bench import run_bench

        run_bench(args.run_dir or Path("runs/reach"), args.quick, args.out, _log)
        return None

    config, paths = prepare_run(_run_dir(args), args.config, args.overrides + _shortcut_overrides(args))
    if args.stage == "configure":
        _log(f"configure: {paths.config} and {paths.params('expert').parent}/ record the config")
        return None
    if args.stage == "status":
        for stage, state in stages.stage_status(config, paths).items():
            _log(f"{stage}: {state}")
        return None
    force, log = args.force, _log
    methods = [args.method] if getattr(args, "method", None) else list(config.irl.methods)
    steps: dict[str, list[Callable[[], None]]] = {
        "expert": [lambda: stages.run_expert(config, paths, force, log)],
        "demos": [lambda: stages.run_demos(config, paths, force, log)],
        "features": [lambda: stages.run_features(config, paths, force, log)],
        "learn": [lambda m=m: stages.run_learn(config, paths, m, force, log) for m in methods]
        + [lambda: stages.write_irl_summary(config, paths)],
        "evaluate": [lambda: scoring.run_evaluate(config, paths, force, log)],
        "report": [lambda: report.run_report(config, paths, force, log)],
    }
    order = list(steps) if args.stage == "pipeline" else [args.stage]
    for stage in order:
        for step in steps[stage]:
            step()


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        run(args)
    except UserError as exc:
        if args.debug:
            traceback.print_exc()
        _log(f"error: {exc}")
        return EXIT_USER
    except KeyboardInterrupt:
        _log("interrupted: finished work is kept; rerun the same command to resume")
        return 130
    except Exception as exc:  # noqa: BLE001  (the one place unexpected errors are reported)
        if args.debug:
            traceback.print_exc()
        _log(f"internal error: {type(exc).__name__}: {exc}; rerun with --debug for the traceback")
        return EXIT_UNEXPECTED
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
