"""`navrun faults [--profile P] [--only NAME] [--fast] [--firmware python|c] [--report FILE]`: the fault matrix.

Each scenario injects one fault into the real setup (the loop, the simulated controller on a pty,
a synthetic or network camera) and checks what navrun did. The table says, for each: the fault,
what was expected, what was observed, and whether that passed. Exit 1 if any scenario failed.
"""

import argparse
import logging
import sys
import time
from pathlib import Path
from typing import Any

from firmware_bridge.simulator.firmwares import DEFAULT_FIRMWARE, FIRMWARES
from profiles import load_profile
from runtime.faults.harness import Context, Outcome, Scenario, temporary_workdir
from runtime.faults.scenarios import scenarios
from runtime.report import write_report

HELP = "run the fault matrix against the real loop and simulated controller; exits 1 on any failure"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--profile", default="spherical", help="a bundled profile name, or a .toml (default spherical)")
    parser.add_argument("--only", action="append", default=[], metavar="NAME", help="run this scenario (repeatable)")
    parser.add_argument("--fast", action="store_true", help="only the fast subset, as CI runs it")
    parser.add_argument("--sigstop-trials", type=int, default=10, help="SIGSTOP trials in host-sigstop (default 10)")
    parser.add_argument(
        "--firmware",
        choices=sorted(FIRMWARES),
        default=DEFAULT_FIRMWARE,
        help="the simulated controller's implementation: the Python reference or the C library (default %(default)s)",
    )
    parser.add_argument("--report", type=Path, help="JSON: every scenario with its measurements")
    parser.add_argument("--list", action="store_true", help="list the scenarios and exit")


def run(args: argparse.Namespace) -> int:
    load_profile(args.profile)  # a bad profile is one line, before anything starts
    if args.report is not None and not args.report.parent.is_dir():
        raise ValueError(f"--report {args.report}: folder {args.report.parent} does not exist")
    if args.sigstop_trials < 1:
        raise ValueError(f"--sigstop-trials must be at least 1, got {args.sigstop_trials}")
    chosen = select(scenarios(args.sigstop_trials), args.only, args.fast)
    if args.list:
        for scenario in chosen:
            print(f"{scenario.name:20s} {'fast' if scenario.fast else '    '}  {scenario.fault}")
        return 0
    results = []
    with temporary_workdir() as tmp:
        context = Context(args.profile, Path(tmp), args.firmware)
        for index, scenario in enumerate(chosen, 1):
            print(f"faults: [{index}/{len(chosen)}] {scenario.name}: {scenario.fault}", file=sys.stderr, flush=True)
            results.append(_run_one(scenario, context))
    print(format_table(results))
    failed = [r["name"] for r in results if r["applicable"] and not r["passed"]]
    ran = sum(r["applicable"] for r in results)
    summary = f"\n{ran - len(failed)}/{ran} scenarios passed"
    if ran < len(results):
        summary += f", {len(results) - ran} not applicable to {args.profile}"
    print(summary + (f"; failed: {', '.join(failed)}" if failed else ""))
    if args.report is not None:
        report = {"profile": args.profile, "firmware": args.firmware, "scenarios": results, "failed": failed}
        write_report(report, args.report)
    return 1 if failed else 0


def select(every: list[Scenario], only: list[str], fast: bool) -> list[Scenario]:
    names = {s.name for s in every}
    unknown = [name for name in only if name not in names]
    if unknown:
        raise ValueError(f"unknown scenario {', '.join(unknown)}; navrun faults --list names them")
    return [s for s in every if (not only or s.name in only) and (not fast or s.fast)]


def _run_one(scenario: Scenario, context: Context) -> dict[str, Any]:
    start = time.monotonic()
    root = logging.getLogger()
    console = root.handlers[:]
    root.handlers[:] = []  # an in-process drive's lines go to the scenario's record, not over the table
    try:
        outcome = scenario.run(context)
    except Exception as exc:  # a scenario that breaks is a failure with its reason, and the rest still run
        outcome = Outcome(False, f"the scenario itself failed: {type(exc).__name__}: {exc}")
    finally:
        root.handlers[:] = console
    return {
        "name": scenario.name,
        "group": scenario.group,
        "fault": scenario.fault,
        "expected": scenario.expected,
        "observed": outcome.observed,
        "passed": outcome.passed,
        "applicable": outcome.applicable,
        "seconds": round(time.monotonic() - start, 1),
        "measurements": outcome.measurements,
    }


def format_table(results: list[dict[str, Any]]) -> str:
    lines = ["| scenario | fault | expected | observed | result |", "|---|---|---|---|---|"]
    for r in results:
        verdict = "n/a" if not r["applicable"] else "pass" if r["passed"] else "**FAIL**"
        lines.append(f"| {r['name']} | {r['fault']} | {r['expected']} | {r['observed']} | {verdict} |")
    return "\n".join(lines)
