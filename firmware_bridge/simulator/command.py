"""`navrun sim-controller`: the emulated motor controller on a pty, for hardware-in-the-loop runs."""

import argparse
import contextlib
import signal
import sys
import tempfile
from pathlib import Path
from types import FrameType

from firmware_bridge.faults import parse_fault_spec
from firmware_bridge.simulator.controller import SimulatedController
from firmware_bridge.simulator.firmwares import DEFAULT_FIRMWARE, FIRMWARES
from firmware_bridge.simulator.history import SimHistory
from profiles import load_profile

HELP = "emulate the motor controller on a pty (prints 'PTY <path>' first)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--profile", required=True, help="platform profile whose plant to emulate")
    parser.add_argument("--fault", default="", metavar="SPEC", help="e.g. 'flip=0.01,disconnect=2+1,reset=5'")
    parser.add_argument("--seed", type=int, default=0, help="seed of the fault injection")
    parser.add_argument(
        "--firmware",
        choices=sorted(FIRMWARES),
        default=DEFAULT_FIRMWARE,
        help="the controller's implementation: the Python reference or the C library (default %(default)s)",
    )
    parser.add_argument("--link", type=Path, help="where to put the pty symlink (default: a temp dir)")
    parser.add_argument("--history", type=Path, help="write the timestamped history here, a JSON line per event")
    parser.add_argument("--duration", type=float, help="exit after this many seconds (default: until SIGTERM)")
    parser.add_argument("--epoch-ns", type=int, help="CLOCK_MONOTONIC time that fault times count from")
    parser.add_argument("--config", type=Path, action="append", default=[], help="TOML overriding the profile")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override one profile key")


def run(args: argparse.Namespace) -> int:
    profile = load_profile(args.profile, args.config, args.set)
    faults = parse_fault_spec(args.fault)
    with contextlib.ExitStack() as stack:
        if args.link is None:
            args.link = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="navrun-sim-"))) / "tty"
        history = SimHistory.counting() if args.history is None else SimHistory.to_file(args.history)
        sim = SimulatedController(
            profile,
            args.link,
            faults,
            seed=args.seed,
            epoch_ns=args.epoch_ns,
            history=history,
            firmware=FIRMWARES[args.firmware],
        )
        _serve(sim, args.duration)
    return 0


def _serve(sim: SimulatedController, duration_s: float | None) -> None:

    def on_signal(signum: int, frame: FrameType | None) -> None:
        sim.stop()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    sim.start()
    try:
        print(f"PTY {sim.link_path}", flush=True)
        sim.run(duration_s)
    finally:
        sim.close()
        sim.history.close()
    print(f"sim-controller: stopped after {sim.history.counts['apply']} applied commands", file=sys.stderr)
