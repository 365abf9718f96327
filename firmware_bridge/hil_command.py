"""`navrun hil`: stream DRIVE to the simulated controller over a pty under faults, or to a board on
--port, and check safety."""

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from firmware_bridge.faults import FaultSpec, parse_fault_spec
from firmware_bridge.hil import run_hil
from firmware_bridge.mavlink.url import is_mavlink_url, parse_mavlink_url
from firmware_bridge.simulator.firmwares import DEFAULT_FIRMWARE, FIRMWARES
from profiles import load_profile

HELP = "hardware-in-the-loop run against the simulated controller or a board; exits 1 if a safety check fails"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--profile", required=True, help="platform profile (spherical, scooter, or a .toml)")
    parser.add_argument("--fault", default="", metavar="SPEC", help="e.g. 'flip=0.01,reset=5,host_stall=7+1'")
    parser.add_argument("--duration", type=float, default=10.0, help="seconds to run (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the fault injection")
    parser.add_argument(
        "--firmware",
        choices=sorted(FIRMWARES),
        default=DEFAULT_FIRMWARE,
        help="the simulated controller's implementation: the Python reference or the C library (default %(default)s)",
    )
    parser.add_argument(
        "--port",
        metavar="URL",
        help="a real controller's port (/dev/ttyUSB0, ...) instead of the simulated one: checked from its telemetry",
    )
    parser.add_argument("--report", type=Path, help="write the JSON report here")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")


def run(args: argparse.Namespace) -> int:
    faults = parse_fault_spec(args.fault)
    if args.duration <= 0:
        raise ValueError(f"--duration must be positive, got {args.duration}")

    def progress(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    if args.port is not None and args.firmware != DEFAULT_FIRMWARE:
        raise ValueError("--firmware chooses the simulated controller's code; the board on --port runs its own")
    if args.port is not None and is_mavlink_url(args.port):
        return _run_on_autopilot(args, faults, None if args.quiet else progress)
    report = run_hil(
        args.profile, faults, args.duration, args.seed, None if args.quiet else progress, args.firmware, args.port
    )
    _write_report(report, args.report)
    print(_board_summary(report) if args.port is not None else _simulator_summary(report, args.firmware))
    if report["late_cause"]:
        print(f"hil: the controller refused commands as late: {report['late_cause']}")
    if report.get("stalls_ms"):
        # Injected faults (host_stall, a disconnect, a reset's re-arm) make these gaps as well as the machine.
        print(f"hil: longest gaps in the host's sending or the controller's ticks: {report['stalls_ms']} ms")
    return _verdict(report)


def _run_on_autopilot(args: argparse.Namespace, faults: FaultSpec, progress: Any) -> int:
    """The MAVLink trial (firmware_bridge.mavlink.hil): its own silence, on the vehicle's clock."""
    parse_mavlink_url(args.port)
    if faults != FaultSpec():
        raise ValueError(
            f"--fault {args.fault}: with a MAVLink port, hil runs its own silence trial; line faults need "
            "the simulated controller (no --port)"
        )
    from firmware_bridge.mavlink.hil import RoverTrial

    report = RoverTrial(load_profile(args.profile), args.port, progress).run()
    _write_report(report, args.report)
    drive, silence, stop = report.get("drive"), report.get("silence"), report.get("safe_stop")
    if drive:
        print(f"hil {report['profile']} on {args.port}: asked {drive['asked']}, measured {drive['measured']}")
    if silence:
        stopped = f"stopped in {silence['stop_mode']} {silence['stop_ms']} ms after the last target"
        print(f"hil: silent: {stopped} (bound {silence['bound_ms']})")
    if stop:
        print(f"hil: safe stop acknowledged in {stop['ack_ms']:.1f} ms (bound {stop['bound_ms']})")
    return _verdict(report)


def _write_report(report: dict[str, Any], path: Path | None) -> None:
    if path:
        path.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")


def _verdict(report: dict[str, Any]) -> int:
    """Exit 1, naming them, if any check failed."""
    failed = [name for name, ok in report["checks"].items() if not ok]
    if failed:
        print(f"hil: FAILED checks: {', '.join(failed)}", file=sys.stderr)
        return 1
    print("hil: all checks passed")
    return 0


def _simulator_summary(report: dict[str, Any], firmware: str) -> str:
    return (
        f"hil {report['profile']} ({firmware} firmware): "
        f"sent {report['commands_sent']}, applied {report['commands_applied']}, "
        f"forged {report['forged_commands']}, stale {report['stale_applies']}, late refused {report['late_rejected']}, "
        f"crc errors {report['crc_errors']}, "
        f"reconnects {report['reconnects']}, failsafe trips {report['failsafe_trips']}, "
        f"max stop latency {report['max_stop_latency_ms']:.1f} ms "
        f"(limit {report['stop_latency_limit_ms']:.0f})"
    )


def _board_summary(report: dict[str, Any]) -> str:
    bound = report["max_stop_latency_bound_ms"]
    stop = "no stop on silence tried" if bound is None else f"stopped on silence within {bound} ms"
    return (
        f"hil {report['profile']} on {report['port']}: sent {report['commands_sent']}, "
        f"telemetry {report['telemetry_received']}, late refused {report['late_rejected']}, "
        f"crc errors {report['crc_errors']}, reconnects {report['reconnects']}, "
        f"{stop} (limit {report['stop_latency_limit_ms']:.0f})"
    )
