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

from profiles import available_profiles, load_profile
from runtime.drive import drive
from runtime.logs import configure_logging
from runtime.options import add_drive_arguments, drive_options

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
    add_drive_arguments(parser, required=False)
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
    return _guarded("navrun", lambda: drive(drive_options(options)), debug)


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
