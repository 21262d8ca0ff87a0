"""The ``irl`` command: one subcommand per pipeline stage, errors as one line and exit code 2.

Only the config is read before a command's own stage module is imported, so a config mistake answers
without loading torch, SB3, the simulator, cvxpy or matplotlib.
"""

import argparse
import signal
import sys
import traceback
from pathlib import Path
from types import FrameType
from typing import Any

from common.errors import UserError
from common.lock import folder_lock
from irl.maths.methods import METHODS
from irl.stages import STAGES

EXIT_OK, EXIT_UNEXPECTED, EXIT_USER = 0, 1, 2
EXIT_SIGNAL = 128  # plus the signal number, as shells report a process killed by a signal

#: The subcommands that are not stages (the stages' come from :data:`irl.stages.STAGES`).
COMMANDS = {
    "pipeline": "run every stage in order, skipping those up to date",
    "configure": "only resolve the config and record it in the run folder",
    "bench": "benchmark rollouts, expert training and the IRL loop; print a table, write JSON",
    "status": "say which stages are up to date, stale or missing",
    "sweep": "run the pipeline once per seed as Ray tasks; statistics over seeds",
}


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _common_options() -> argparse.ArgumentParser:
    """The options every subcommand takes."""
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
    return common


def _parser() -> argparse.ArgumentParser:
    from irl.config import describe_keys

    parser = argparse.ArgumentParser(
        prog="irl",
        description="Apprenticeship learning via inverse RL (Abbeel & Ng 2004) on panda-gym's Panda arm.",
        epilog="config keys (set in the TOML file or with --set section.key=value):\n" + describe_keys(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="stage", required=True, metavar="STAGE")
    helps = {stage.name: stage.help for stage in STAGES} | COMMANDS
    common = _common_options()
    commands = {name: sub.add_parser(name, parents=[common], help=text) for name, text in helps.items()}
    commands["expert"].add_argument(
        "--algo", choices=("td3", "ddpg", "scripted"), help="= --set expert.algo="
    )
    commands["demos"].add_argument("--episodes", type=int, help="= --set demos.episodes=")
    commands["demos"].add_argument(
        "--export-minari",
        metavar="ID",
        help="then write the demonstrations as the new local Minari dataset ID (e.g. panda/reach-expert-v0)",
    )
    for stage in STAGES:
        if stage.per_method:
            commands[stage.name].add_argument(
                "--method", choices=METHODS, help="default: every method in [irl].methods"
            )
    commands["bench"].add_argument(
        "--quick", action="store_true", help="tiny budgets on a throw-away smoke run"
    )
    commands["bench"].add_argument(
        "--out", type=Path, default=Path("runs/bench.json"), help="JSON output file"
    )
    commands["sweep"].add_argument("--seeds", required=True, help="seeds to run, e.g. 0-4 or 0,2,5")
    commands["sweep"].add_argument(
        "--address", help="join the Ray cluster at host:port (default: RAY_ADDRESS, else a local one)"
    )
    commands["sweep"].add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=V1,V2",
        help="a config key's values, each a cell of seed folders (grid/KEY=V/seeds/SEED); repeat: a product",
    )
    commands["sweep"].add_argument(
        "--transfer",
        action="store_true",
        help="each seed also runs `irl transfer` (its agents seeded by the seed); the summary holds them",
    )
    commands["sweep"].add_argument(
        "--peers",
        action="store_true",
        help="each seed also runs `irl peers` (seeded by the seed); its methods join the policies compared",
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
    from irl.runner import load_run, prepare_run, run_pipeline, run_stage, stage_status

    if args.stage == "bench":
        from irl.bench import run_bench

        run_dir = args.run_dir or Path("runs/reach")
        if args.quick:  # a throw-away run folder of its own
            run_bench(run_dir, True, args.out, _log)
            return None
        load_run(run_dir, None, [])
        with folder_lock(run_dir, args.command_line):
            run_bench(run_dir, False, args.out, _log)
        return None
    if args.stage == "sweep":
        from irl.grid import parse_grid
        from irl.sweep import parse_seeds, run_sweep

        if args.config is None:
            raise UserError("irl sweep needs --config CONFIG, the experiment every seed runs")
        seeds, grid, run_dir = parse_seeds(args.seeds), parse_grid(args.grid), _run_dir(args)
        with folder_lock(run_dir, args.command_line):
            run_sweep(
                args.config,
                run_dir,
                seeds,
                address=args.address,
                overrides=args.overrides,
                log=_log,
                grid=grid,
                transfer=args.transfer,
                peers=args.peers,
            )
        return None
    overrides = args.overrides + _shortcut_overrides(args)
    if args.stage == "status":  # read-only: no lock, nothing recorded
        config, paths = load_run(_run_dir(args), args.config, overrides)
        for stamp, state in stage_status(config, paths).items():
            _log(f"{stamp}: {state}")
        return None
    run_dir = _run_dir(args)
    load_run(run_dir, args.config, overrides)  # a config mistake answers before the folder is made
    with folder_lock(run_dir, args.command_line):
        config, paths = prepare_run(run_dir, args.config, overrides)
        if args.stage == "configure":
            _log(f"configure: {paths.config} and {paths.params('expert').parent}/ record the config")
        elif args.stage == "pipeline":
            run_pipeline(config, paths, args.force, _log)
        else:
            methods = [args.method] if getattr(args, "method", None) else None
            run_stage(args.stage, config, paths, args.force, _log, methods)
            if getattr(args, "export_minari", None):
                from irl.pipeline.demos import export_demos

                export_demos(config, paths, args.export_minari, _log)
    return None


class _Terminated(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C: finished work is kept and the process exits 128 + 15."""


def _on_signal(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt if signum == signal.SIGINT else _Terminated


def _handle_interruptions() -> dict[int, Any]:
    """Turn SIGINT and SIGTERM into exceptions whatever the parent did (a shell that starts a job in
    the background without job control hands it SIGINT ignored, which Python would keep); return the
    handlers they replace."""
    return {signum: signal.signal(signum, _on_signal) for signum in (signal.SIGINT, signal.SIGTERM)}


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    args.command_line = " ".join(["irl", *(sys.argv[1:] if argv is None else argv)])  # names a lock's holder
    previous = _handle_interruptions()
    try:
        run(args)
    except UserError as exc:
        if args.debug:
            traceback.print_exc()
        _log(f"error: {exc}")
        return EXIT_USER
    except KeyboardInterrupt as exc:
        _log("interrupted: finished work is kept; rerun the same command to resume")
        return EXIT_SIGNAL + (signal.SIGTERM if isinstance(exc, _Terminated) else signal.SIGINT)
    except Exception as exc:  # noqa: BLE001  (the one place unexpected errors are reported)
        if args.debug:
            traceback.print_exc()
        _log(f"internal error: {type(exc).__name__}: {exc}; rerun with --debug for the traceback")
        return EXIT_UNEXPECTED
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
