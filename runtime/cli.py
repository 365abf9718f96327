"""`navrun`: the one console script.

`navrun --profile P` drives. Other commands (check, the simulator, the HIL harness, export) plug in
through the `navrun.commands` entry-point group; each is a module with HELP, add_arguments(parser)
and run(args). Exit codes: 0 success, 1 a runtime fault or failed check, 2 a usage or configuration
error.
"""

import argparse
import logging
import sys
from collections.abc import Callable, Sequence
from importlib.metadata import EntryPoint, entry_points
from importlib.metadata import version as package_version
from pathlib import Path

from profiles import available_profiles, load_profile
from runtime.drive import DriveOptions, drive
from runtime.logs import configure_logging
from runtime.options import add_profile_arguments, add_record_arguments
from runtime.sources.sim_world import WorldOptions

log = logging.getLogger("navrun")
EXTRA_FOR_MODULE = {"torch": "export", "onnx": "export", "pymavlink": "mavlink"}


def _commands() -> dict[str, EntryPoint]:
    return {ep.name: ep for ep in entry_points(group="navrun.commands")}


def _top_parser(commands: dict[str, EntryPoint]) -> argparse.ArgumentParser:
    listing = "\n".join(f"  navrun {name} ..." for name in sorted(commands))
    parser = argparse.ArgumentParser(
        prog="navrun",
        description="Edge-inference runtime: drives a robot from an ONNX navigation network.",
        epilog=f"commands (navrun COMMAND --help):\n{listing}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_profile_arguments(parser, required=False)
    parser.add_argument("--frames", type=int, help="stop after this many ticks")
    parser.add_argument("--duration", type=float, help="stop after this many seconds")
    parser.add_argument("--report", type=Path, help="write the JSON run report here")
    parser.add_argument("--quiet", action="store_true", help="no live status line")
    parser.add_argument("--loop", action="store_true", help="play a video file or image folder round and round")
    add_record_arguments(parser)
    world = parser.add_argument_group("simulated world (the default of the bundled profiles; docs/sim.md)")
    world.add_argument("--sim", action="store_true", help="drive the simulated world: --camera sim:// --port sim://")
    world.add_argument("--sim-seed", type=int, help="course seed (default 0)")
    world.add_argument("--sim-style", help="default, varied, alt, or a style file (.toml) (default: default)")
    world.add_argument("--sim-length", type=float, help="course length in metres (default: the world's own)")
    world.add_argument(
        "--lockstep",
        action=argparse.BooleanOptionalAction,
        help="the world skips idle time and runs as fast as it can (default: the profile's world.lockstep)",
    )
    parser.add_argument("--list-profiles", action="store_true", help="list the bundled platform profiles")
    parser.add_argument("--version", action="version", version=f"navrun {package_version('navrun')}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    return parser


def _list_profiles() -> int:
    for name in available_profiles():
        print(f"{name:12s} {load_profile(name).description}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    configure_logging()
    debug = "--debug" in args
    commands = _commands()
    if args and args[0] in commands:
        return _run_command(args[0], commands[args[0]], [a for a in args[1:] if a != "--debug"], debug)
    parser = _top_parser(commands)
    options = parser.parse_args(args)
    if options.list_profiles:
        return _guarded("navrun", _list_profiles, debug)
    if options.profile is None:
        parser.print_help(sys.stderr)
        return 2
    for name, value in (
        ("--frames", options.frames),
        ("--duration", options.duration),
        ("--sim-length", options.sim_length),
    ):
        if value is not None and value <= 0:
            log.error("%s must be positive, got %s", name, value)
            return 2
    drive_options = DriveOptions(
        profile=options.profile,
        configs=options.config,
        sets=options.set,
        camera=options.camera,
        port=options.port,
        model=options.model,
        frames=options.frames,
        duration_s=options.duration,
        report=options.report,
        quiet=options.quiet,
        loop=options.loop,
        sim=options.sim,
        world=WorldOptions(options.sim_seed or 0, options.sim_style or "default", options.lockstep, options.sim_length),
        world_flags=tuple(
            flag
            for flag, value in (
                ("--sim-seed", options.sim_seed),
                ("--sim-style", options.sim_style),
                ("--sim-length", options.sim_length),
                ("--lockstep/--no-lockstep", options.lockstep),
            )
            if value is not None
        ),
        record=options.record,
        record_codec=options.record_codec,
    )
    return _guarded("navrun", lambda: drive(drive_options), debug)


def _run_command(name: str, entry: EntryPoint, argv: list[str], debug: bool) -> int:
    try:
        module = entry.load()
    except ImportError as exc:
        missing = (exc.name or "").split(".")[0]
        extra = EXTRA_FOR_MODULE.get(missing)
        hint = f"; install it with: pip install 'navrun[{extra}]'" if extra else ""
        log.error("needs %s which is not installed%s", missing or "a module", hint, extra={"prog": f"navrun {name}"})
        return 2
    parser = argparse.ArgumentParser(prog=f"navrun {name}", description=module.HELP)
    parser.add_argument("--debug", action="store_true", help="show tracebacks")
    module.add_arguments(parser)
    options = parser.parse_args(argv)
    return _guarded(f"navrun {name}", lambda: module.run(options), debug)


def _guarded(prog: str, action: Callable[[], int], debug: bool) -> int:
    """One line on stderr instead of a traceback: exit 2 for configuration errors, 1 for faults."""
    try:
        return action()
    except KeyboardInterrupt:
        return 130
    except Exception as exc:
        if debug:
            raise
        where = {"prog": prog}
        if isinstance(exc, ValueError):
            log.error("%s", exc, extra=where)
            return 2
        log.error("%s: %s (run with --debug for the traceback)", type(exc).__name__, exc, extra=where)
        return 1


if __name__ == "__main__":
    sys.exit(main())
