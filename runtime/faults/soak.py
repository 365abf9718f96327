"""`navrun soak --profile P --duration 30m`: a long run at the profile's rate, with faults at random.

navrun drives synthetic frames into the simulated controller on a pty, in this process, while the
line is noisy throughout and, every `--fault-every` seconds on average, one fault strikes: an
unplug, a reset, a deaf or tripped controller, a burst, a non-finite model output, a frozen or
malformed camera frame, an overrun. Afterwards every command the controller applied is audited
against what navrun sent, and each fault is checked for recovery: the robot drove again before the
next one. RSS is sampled every 5 s, for navrun and for the controller's process.

The soak lifts the profile's re-arm cap: it injects faults on purpose, more often than the cap
allows. `navrun faults` checks the cap itself (link-trips).
"""

import argparse
import json
import os
import random
import re
import resource
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from firmware_bridge.faults import Window
from firmware_bridge.hil_checks import SentCommand, audit_commands
from firmware_bridge.simulator.history import SimHistory
from profiles import load_profile
from runtime.drive import DriveOptions, drive
from runtime.faults.harness import MS, Controller, sent_this_tick, temporary_workdir
from runtime.faults.inject import Clock, Injection
from runtime.loop import ControlLoop
from runtime.report import write_report

HELP = "a long run at the profile's rate with faults at random: RSS growth, miss bursts, safety counters"
NOISE = "flip=0.0002,drop=0.0002,garbage=0.002"  # always on: a line that is never quite clean
LINK_FAULTS = ("disconnect", "reset", "stall", "burst", "trip")
LOOP_FAULTS = ("nonfinite", "frozen", "malformed", "overrun")
# How long each lasts; reset and trip are instants.
FAULT_S = {
    "disconnect": 1.0,
    "stall": 1.0,
    "burst": 0.3,
    "nonfinite": 0.2,
    "frozen": 0.5,
    "malformed": 0.3,
    "overrun": 0.3,
}
# From a fault's end to the next fault at least: a disconnect's reconnect and re-arm took 2.1 s
# on the 2-core development VM, and a soak with faults every 5 s drew one 2.0 s after another.
RECOVERY_S = 4.0
RSS_EVERY_NS = 5_000_000_000
SETTLE_S = 120.0  # RSS growth is measured from here: arenas fill, and the first minute's summary allocates once
MEASURED_S = 60.0  # and over at least this long after it, or not at all
RSS_LIMIT_MB = 5.0
PAGE = os.sysconf("SC_PAGE_SIZE")


@dataclass(frozen=True)
class Fault:
    kind: str
    t_s: float
    duration_s: float


def plan(rng: random.Random, duration_s: float, every_s: float) -> list[Fault]:
    """Faults at random times, one at a time, from 5 s in to 10 s before the end, each at least
    RECOVERY_S after the one before ended: a fault that came sooner would be judged unrecovered
    for want of time, not for a fault of navrun's."""
    faults, t, ended = [], 5.0, 0.0
    while True:
        t = max(t + rng.uniform(0.5 * every_s, 1.5 * every_s), ended + RECOVERY_S)
        if t > duration_s - 10:
            return faults
        kind = rng.choice(LINK_FAULTS + LOOP_FAULTS)
        faults.append(Fault(kind, round(t, 3), FAULT_S.get(kind, 0.0)))
        ended = t + faults[-1].duration_s


def link_spec(faults: list[Fault]) -> str:
    items = [NOISE]
    for f in faults:
        if f.kind in ("reset", "trip"):
            items.append(f"{f.kind}={f.t_s}")
        elif f.kind in LINK_FAULTS:
            items.append(f"{f.kind}={f.t_s}+{f.duration_s}")
    return ",".join(items)


def injection(faults: list[Fault], period_ms: float) -> Injection:
    def windows(kind: str) -> tuple[Window, ...]:
        return tuple(Window(f.t_s, f.duration_s) for f in faults if f.kind == kind)

    return Injection(
        frozen=windows("frozen"),
        malformed=windows("malformed"),
        nonfinite=windows("nonfinite"),
        overrun=windows("overrun"),
        overrun_ms=1.2 * period_ms,
    )


def rss_mb(pid: int | str) -> float:
    with open(f"/proc/{pid}/statm", encoding="ascii") as f:
        return int(f.read().split()[1]) * PAGE / 2**20


class SoakWatch:
    """On the control thread after each tick: streams what was sent to a file, samples RSS every 5 s,
    and counts runs of consecutive deadline misses."""

    def __init__(self, sent_path: Path, controller_pid: int, start_ns: int) -> None:
        self._sent = sent_path.open("w", encoding="ascii")
        self.controller_pid = controller_pid
        self.start_ns = start_ns
        self.rss: list[tuple[float, float, float]] = []  # (t_s, navrun MB, controller MB)
        self.miss_bursts: dict[int, int] = {}  # length in ticks -> how many
        self._run = 0
        self._misses = 0
        self._next_rss_ns = start_ns

    def after_tick(self, loop: ControlLoop) -> None:
        sent = sent_this_tick(loop)
        if sent is not None:
            self._sent.write(
                f"{sent.t_ns} {sent.seq} {sent.steer_cdeg} {sent.speed_mm_s} {sent.ttl_ms} {sent.lateral_mm_s}\n"
            )
        missed = loop.counters.deadline_misses != self._misses
        self._misses = loop.counters.deadline_misses
        if missed:
            self._run += 1
        elif self._run:
            self.miss_bursts[self._run] = self.miss_bursts.get(self._run, 0) + 1
            self._run = 0
        now = time.monotonic_ns()
        if now >= self._next_rss_ns:
            self._next_rss_ns += RSS_EVERY_NS
            t_s = (now - self.start_ns) / 1e9
            self.rss.append((round(t_s, 1), rss_mb("self"), rss_mb(self.controller_pid)))
            if len(self.rss) % 12 == 0:  # a line a minute
                _, navrun_mb, controller_mb = self.rss[-1]
                line = f"{t_s / 60:5.1f} min  RSS navrun {navrun_mb:.1f} MB, controller {controller_mb:.1f} MB"
                print(f"soak: {line}  misses {self._misses}", file=sys.stderr, flush=True)

    def report(self, loop: ControlLoop) -> dict[str, Any]:
        self._sent.close()
        return {}


@dataclass
class SoakResult:
    checks: dict[str, bool] = field(default_factory=dict)
    report: dict[str, Any] = field(default_factory=dict)


def soak(profile_ref: str, duration_s: float, seed: int, every_s: float) -> SoakResult:
    profile = load_profile(profile_ref)
    faults = plan(random.Random(seed), duration_s, every_s)
    with temporary_workdir() as tmp:
        workdir = Path(tmp)
        controller = Controller(workdir, profile_ref, link_spec(faults)).start()
        try:
            pid = controller.process.pid
            assert pid is not None
            watch = SoakWatch(workdir / "sent.txt", pid, controller.epoch_ns)
            options = DriveOptions(
                profile=profile_ref,
                sets=["deadline.max_rearms=1000000"],
                camera="synthetic://",
                port=controller.pty,
                duration_s=duration_s,
                report=workdir / "report.json",
                quiet=True,
                observer=watch,
                wrap=replace(injection(faults, 1000 / profile.rate_hz), clock=Clock(controller.epoch_ns)).wrap,
            )
            drive(options)
            peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        finally:
            controller.stop()
        run_report = json.loads((workdir / "report.json").read_text())
        history = controller.history()
        sent = [SentCommand(*map(int, line.split())) for line in (workdir / "sent.txt").open(encoding="ascii")]
    audit = audit_commands(sent, history)
    recovered = _recoveries(faults, history, controller, duration_s)
    rss: dict[str, Any] = {"navrun": _growth(watch.rss, 1), "controller": _growth(watch.rss, 2)}
    result = SoakResult()
    result.checks = {
        "no_forged_commands": not audit.forged,
        "no_stale_applies": audit.stale_applies == 0,
        "every_fault_recovered": all(r["recovered"] for r in recovered),
    }
    for process in ("navrun", "controller"):
        growth = rss[process]["growth_mb"]
        if growth is not None:  # a run too short to measure growth has no RSS check
            result.checks[f"{process}_rss_growth_within_5_mb"] = growth <= RSS_LIMIT_MB
    rss["navrun_peak_mb"] = round(peak_mb, 1)
    result.report = {
        "profile": profile.name,
        "duration_s": duration_s,
        "seed": seed,
        "ticks": run_report["frames"],
        "faults": recovered,
        "rss": rss,
        "rss_samples": watch.rss,
        "deadline_miss_bursts": {str(k): v for k, v in sorted(watch.miss_bursts.items())},
        "safety": {
            "commands_sent": len(sent),
            "commands_applied": len(history.of_kind("apply")),
            "forged_commands": len(audit.forged),
            "stale_applies": audit.stale_applies,
            "max_stop_latency_ms": audit.max_stop_latency_ms,
            "deadline_misses": run_report["deadline_misses"],
            "safe_stops": run_report["safe_stops"],
            "nonfinite_outputs": run_report["nonfinite_outputs"],
            "malformed_frames": run_report["malformed_frames"],
            "repeated_frames": run_report["repeated_frames"],
            "crc_errors": run_report["link"]["crc_errors"],
            "reconnects": run_report["link"]["reconnects"],
        },
        "checks": result.checks,
        "ok": all(result.checks.values()),
    }
    return result


def _recoveries(faults: list[Fault], history: SimHistory, controller: Controller, duration_s: float) -> list[dict]:
    """Each fault with whether the controller applied a command again after it ended, before the next."""
    applies = [e["t_ns"] for e in history.of_kind("apply")]
    ends = [controller.at(f.t_s + f.duration_s) for f in faults]
    limits = [controller.at(f.t_s) for f in faults[1:]] + [controller.at(duration_s + 5)] * bool(faults)
    out = []
    for fault, end, limit in zip(faults, ends, limits, strict=True):
        again = next((t for t in applies if end <= t < limit), None)
        out.append({
            "kind": fault.kind, "t_s": fault.t_s, "duration_s": fault.duration_s, "recovered": again is not None,
            "drove_again_after_s": None if again is None else round((again - end) / MS / 1000, 2),
        })  # fmt: skip
    return out


def _growth(samples: list[tuple[float, float, float]], column: int) -> dict[str, float | None]:
    """RSS from SETTLE_S to the end; growth is None when that is shorter than MEASURED_S."""
    settled = [s for s in samples if s[0] >= SETTLE_S]
    first, last = (settled or samples[-1:])[0], samples[-1]
    measured = bool(settled) and last[0] - first[0] >= MEASURED_S
    growth = last[column] - first[column]
    return {
        "at_start_mb": round(samples[0][column], 2),
        "settled_mb": round(first[column], 2) if settled else None,
        "end_mb": round(last[column], 2),
        "growth_mb": round(growth, 2) if measured else None,
        "kb_per_min": round(1024 * growth / ((last[0] - first[0]) / 60), 1) if measured else None,
    }


def parse_duration(text: str) -> float:
    """'90', '90s', '30m', '1.5h' -> seconds; raises ValueError in one line."""
    match = re.fullmatch(r"(\d+(?:\.\d+)?)([smh]?)", text.strip())
    if not match or float(match[1]) <= 0:
        raise ValueError(f"--duration {text!r}: expected a positive number of seconds, or 30m, 1h")
    return float(match[1]) * {"": 1, "s": 1, "m": 60, "h": 3600}[match[2]]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--profile", default="spherical", help="a bundled profile name, or a .toml (default spherical)")
    parser.add_argument("--duration", default="30m", help="how long: 90s, 30m, 1h (default 30m)")
    parser.add_argument("--fault-every", type=float, default=30.0, help="mean seconds between faults (default 30)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the fault plan (default 0)")
    parser.add_argument("--report", type=Path, help="JSON: faults, RSS samples, miss bursts, safety counters")


def run(args: argparse.Namespace) -> int:
    duration_s = parse_duration(args.duration)
    if args.fault_every < 5:
        raise ValueError(
            f"--fault-every must be at least 5 s, got {args.fault_every:g}: each fault needs time to recover"
        )
    if args.report is not None and not args.report.parent.is_dir():
        raise ValueError(f"--report {args.report}: folder {args.report.parent} does not exist")
    if not plan(random.Random(args.seed), duration_s, args.fault_every):
        raise ValueError(
            f"--duration {args.duration} holds no fault at one every ~{args.fault_every:g} s (faults start 5 s in"
            " and end 10 s before the end): make it longer"
        )
    load_profile(args.profile)
    print(f"soak: {args.profile} for {duration_s / 60:g} min, a fault every ~{args.fault_every:g} s", file=sys.stderr)
    result = soak(args.profile, duration_s, args.seed, args.fault_every)
    report = result.report
    if args.report is not None:
        write_report(report, args.report)
    rss, safety = report["rss"], report["safety"]
    recovered = sum(f["recovered"] for f in report["faults"])
    if rss["navrun"]["growth_mb"] is None:
        growth = f"RSS growth not measured: the run is shorter than {(SETTLE_S + MEASURED_S) / 60:g} min"
    else:
        growth = (f"RSS growth after {SETTLE_S / 60:g} min: navrun {rss['navrun']['growth_mb']:+.2f} MB, "
                  f"controller {rss['controller']['growth_mb']:+.2f} MB")  # fmt: skip
    print(f"{report['ticks']} ticks; {recovered}/{len(report['faults'])} faults recovered; "
          f"forged {safety['forged_commands']}, stale applies {safety['stale_applies']}; {growth}; "
          f"miss bursts {report['deadline_miss_bursts']}")  # fmt: skip
    for name, ok in result.checks.items():
        print(f"{'ok  ' if ok else 'FAIL'} {name}")
    return 0 if report["ok"] else 1
