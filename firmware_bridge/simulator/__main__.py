"""`python -m firmware_bridge.simulator` is `navrun sim-controller`, for spawning without the CLI."""

from firmware_bridge.child_process import outlive_unit_wide_signals

outlive_unit_wide_signals()  # before the slow imports: see firmware_bridge/child_process.py

import argparse
import sys

from firmware_bridge.errors import FirmwareBuildError
from firmware_bridge.simulator import command


def main() -> int:
    parser = argparse.ArgumentParser(prog="navrun sim-controller", description=command.HELP)
    command.add_arguments(parser)
    try:
        return command.run(parser.parse_args())
    except ValueError as exc:  # profile and fault SPEC errors: one line, no traceback
        print(f"navrun sim-controller: {exc}", file=sys.stderr)
        return 2
    except FirmwareBuildError as exc:  # no compiler for --firmware c: the parent shows this line
        print(f"navrun sim-controller: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
