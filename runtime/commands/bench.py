"""`navrun bench --profile P`: the real loop at the profile's rate, measured tick by tick.

It drives `synthetic://` frames of the profile's camera format into the simulated controller on a
pty, through the same drive() a robot runs. The report is the standard run report plus a `bench`
section: the process's CPU use and how each tick's numbers were kept. `--csv` writes one row per
tick, every stage in microseconds; `--plot` draws them (with matplotlib, the `plot` extra).
A benchmark prints numbers and judges none: docs/latency.md says how to read them.
"""

import argparse
import csv
import logging
import math
import os
import resource
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from profiles import Profile, load_profile
from runtime.commands.bench_compare import compare, format_table
from runtime.drive import DriveOptions, check_writable_folder, drive
from runtime.loop import SERIES, ControlLoop
from runtime.options import add_record_arguments
from runtime.report import write_report
from runtime.supervisor import Action

HELP = "profile the loop's latency at the profile's rate: report, per-tick CSV, plot"
DEFAULT_DURATION_S = 10.0
MAX_RATE_TRIAL_S = 10.0
MIN_TRIAL_S = 2.0  # start-up and arming (0.5 s of commands) take about a second of it
MAX_RATE_RESOLUTION = 0.05  # bisect until the bounds are within 5% of each other
BUDGETS = ("capture_ms", "preprocess_ms", "infer_ms", "filter_ms", "actuate_ms", "total_ms")
ACTIONS = list(Action)


class TickLog:
    """Every tick's samples, in preallocated rows; more rows are added between ticks, never in one."""

    CHUNK = 4096

    def __init__(
        self, expected_ticks: int, deadline_ns: int, max_rate: tuple[float, list[dict[str, float]]] | None = None
    ) -> None:
        self.deadline_ns = deadline_ns
        self.max_rate = max_rate
        self._expected = expected_ticks
        # The loop's series, a pipeline's per-model lines among them; known from the first tick.
        self.series: tuple[str, ...] = SERIES
        self.stage_lines: tuple[str, ...] = ()
        self._rows = np.empty((0, len(SERIES)), np.int64)
        self._t_ns = np.empty(0, np.int64)
        self._actions = np.empty(0, np.int8)  # index into ACTIONS
        self.ticks = 0
        self._start_ns = 0
        self._cpu_start = os.times()

    def after_tick(self, loop: ControlLoop) -> None:
        now = time.monotonic_ns()
        if self.ticks == 0:
            self._start_ns, self._cpu_start = now, os.times()
            self.series, self.stage_lines = loop.series, loop.stage_lines
            self._rows = np.empty((self._expected + self.CHUNK, len(self.series)), np.int64)
            self._t_ns = np.empty(len(self._rows), np.int64)
            self._actions = np.empty(len(self._rows), np.int8)
        if self.ticks == len(self._rows):
            self._rows = np.concatenate((self._rows, np.empty((self.CHUNK, len(self.series)), np.int64)))
            self._t_ns = np.concatenate((self._t_ns, np.empty(self.CHUNK, np.int64)))
            self._actions = np.concatenate((self._actions, np.empty(self.CHUNK, np.int8)))
        row = self._rows[self.ticks]
        for i, series in enumerate(self.series):
            row[i] = loop.last_tick[series]
        self._t_ns[self.ticks] = now - self._start_ns
        self._actions[self.ticks] = ACTIONS.index(loop.last_action)
        self.ticks += 1

    def report(self, loop: ControlLoop) -> dict[str, Any]:
        wall_s = (time.monotonic_ns() - self._start_ns) / 1e9
        cpu = os.times()
        user, system = cpu.user - self._cpu_start.user, cpu.system - self._cpu_start.system
        usage = resource.getrusage(resource.RUSAGE_SELF)
        return {
            "bench": {
                "ticks_recorded": self.ticks,
                "outside_infer_ms": self.outside_infer_ms(),
                "cpu": {
                    "user_s": round(user, 3),
                    "system_s": round(system, 3),
                    # Of one core, for the whole process: the loop, the camera's grabber, the report thread.
                    "percent_of_one_core": round(100 * (user + system) / wall_s, 1) if wall_s > 0 else None,
                    "involuntary_context_switches": usage.ru_nivcsw,
                },
                "deadline_ms": self.deadline_ns / 1e6,
            },
            **({} if self.max_rate is None else {"max_rate_hz": self.max_rate[0], "max_rate_trials": self.max_rate[1]}),
        }

    def outside_infer_ms(self) -> dict[str, float | None]:
        """Per tick that ran the model: its time from release to the end, less the inference, which
        is what the runtime adds around the network (the 0.5 ms p99 goal of docs/latency.md)."""
        rows = self._rows[: self.ticks]
        infer, from_release = rows[:, self.series.index("infer")], rows[:, self.series.index("from_release")]
        outside = (from_release - infer)[infer >= 0] / 1e6
        if outside.size == 0:
            return {"p50": None, "p99": None, "max": None}
        p50, p99 = np.percentile(outside, (50, 99))
        return {"p50": round(float(p50), 4), "p99": round(float(p99), 4), "max": round(float(outside.max()), 4)}

    def write_csv(self, path: Path) -> None:
        with path.open("w", newline="", encoding="utf-8") as f:
            writer = csv.writer(f)
            writer.writerow(("t_s", *(f"{series}_us" for series in self.series), "action", "deadline_missed"))
            from_release = self.series.index("from_release")
            for i in range(self.ticks):
                row = self._rows[i]
                samples = ["" if ns < 0 else f"{ns / 1000:.1f}" for ns in row]
                missed = int(row[from_release] > self.deadline_ns)
                action = ACTIONS[self._actions[i]].value
                writer.writerow([f"{self._t_ns[i] / 1e9:.6f}", *samples, action, missed])

    def plot(self, path: Path, title: str) -> None:
        import matplotlib

        matplotlib.use("Agg")  # files only, no display
        logging.getLogger("matplotlib").setLevel(logging.WARNING)  # not its font-cache notes
        from matplotlib import pyplot as plt

        rows, t_s = self._rows[: self.ticks] / 1000, self._t_ns[: self.ticks] / 1e9
        figure, (histograms, timeline) = plt.subplots(2, 1, figsize=(11, 8))
        for stage in (*self.stage_lines, "end_to_end"):
            values = rows[:, self.series.index(stage)]
            values = values[values >= 0]
            if values.size:
                histograms.hist(values, bins=100, histtype="step", label=stage)
        histograms.set(xlabel="latency (us)", ylabel="ticks", yscale="log", title=title)
        histograms.legend()
        for series in ("from_release", "end_to_end"):
            values = rows[:, self.series.index(series)]
            kept = values >= 0
            timeline.plot(t_s[kept], values[kept] / 1000, ".", markersize=2, label=series)
        timeline.axhline(self.deadline_ns / 1e6, color="red", label="deadline (budget.total_ms)")
        timeline.set(xlabel="time (s)", ylabel="latency (ms)")
        timeline.legend()
        figure.tight_layout()
        figure.savefig(path, dpi=100)
        plt.close(figure)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--profile", required=True, help="a bundled profile name, or a .toml")
    length = parser.add_mutually_exclusive_group()
    length.add_argument("--frames", type=int, help="ticks to run")
    length.add_argument("--duration", type=float, help=f"seconds to run (default {DEFAULT_DURATION_S:g})")
    parser.add_argument("--rate", type=float, help="loop rate in Hz (default: the profile's)")
    parser.add_argument("--report", type=Path, help="the JSON run report, with the bench section")
    parser.add_argument("--csv", type=Path, help="one row per tick, every stage in microseconds")
    parser.add_argument("--plot", type=Path, help="PNG: per-stage histograms and the timeline (needs matplotlib)")
    parser.add_argument("--quiet", action="store_true", help="no live status line")
    add_record_arguments(parser)
    parser.add_argument("--web", metavar="[HOST:]PORT", help="serve the page while benchmarking (docs/own-robot.md)")
    parser.add_argument("--live", metavar="[HOST:]PORT", help="publish to Foxglove live while benchmarking")
    parser.add_argument(
        "--compare",
        action="store_true",
        help="variants interleaved in one run, as ratios against the profile's configuration (docs/latency.md)",
    )
    parser.add_argument("--int8-model", type=Path, help="an INT8 model to compare with the FP32 one (--compare)")
    parser.add_argument(
        "--max-rate",
        action="store_true",
        help=f"find the highest rate with no deadline miss over {MAX_RATE_TRIAL_S:g} s; writes max_rate_hz",
    )
    parser.add_argument(
        "--trial-duration",
        type=float,
        default=MAX_RATE_TRIAL_S,
        help=f"with --max-rate: seconds each trial rate runs (default {MAX_RATE_TRIAL_S:g}); shorter finds less",
    )


def run(args: argparse.Namespace) -> int:
    for name, value in (("--frames", args.frames), ("--duration", args.duration), ("--rate", args.rate)):
        if value is not None and value <= 0:
            raise ValueError(f"{name} must be positive, got {value}")
    if args.trial_duration < MIN_TRIAL_S:
        raise ValueError(
            f"--trial-duration must be at least {MIN_TRIAL_S:g} s, got {args.trial_duration:g}: "
            "a shorter trial ends before the controller has armed and the loop drives"
        )
    if args.plot is not None:
        _check_matplotlib()
    for option, path in (("--csv", args.csv), ("--plot", args.plot), ("--report", args.report)):
        check_writable_folder(option, path)
    base = load_profile(args.profile)
    rate = args.rate or base.rate_hz
    if args.compare:
        return _compare(args, base, rate)
    max_rate = _max_rate(args.profile, base, args.trial_duration) if args.max_rate else None
    duration_s = None if args.frames else (args.duration or DEFAULT_DURATION_S)
    options = _bench_options(args.profile, base, rate, args.frames, duration_s, args.report, args.quiet)
    options.record, options.record_codec = args.record, args.record_codec
    options.web, options.live = args.web, args.live
    expected = args.frames or round((duration_s or 0) * rate)
    log = TickLog(expected, round(min(base.budget.total_ms, 1000 / rate) * 1e6), max_rate)
    options.observer = log
    status = drive(options)
    if args.csv is not None:
        log.write_csv(args.csv)
        print(f"wrote {args.csv} ({log.ticks} ticks)", file=sys.stderr)
    if args.plot is not None:
        log.plot(args.plot, f"navrun bench {base.name} at {rate:g} Hz, {log.ticks} ticks")
        print(f"wrote {args.plot}", file=sys.stderr)
    return status


def _compare(args: argparse.Namespace, base: Profile, rate: float) -> int:
    if args.int8_model is not None and not args.int8_model.is_file():
        raise ValueError(f"--int8-model {args.int8_model} does not exist")
    ticks = args.frames or round((args.duration or DEFAULT_DURATION_S) * rate)
    result = compare(args.profile, base, rate, rate_overrides(base, rate), ticks, args.int8_model)
    print(format_table(result))
    if args.report is not None:
        write_report({"profile": base.name, "rate_hz": rate, "compare": result}, args.report)
    return 0


def rate_overrides(profile: Profile, rate_hz: float) -> list[str]:
    """The profile at another rate: the camera delivers at that rate, and above the profile's own
    rate every budget shrinks in proportion, so that the deadline stays within the period."""
    factor = min(1.0, (1000.0 / rate_hz) / profile.budget.total_ms)
    sets = [f"rate_hz={rate_hz}", f"camera.fps={rate_hz}"]
    # Rounded down to the nanosecond: a budget scaled to the period exactly can come out a hair above it.
    scaled = {name: math.floor(getattr(profile.budget, name) * factor * 1e6) / 1e6 for name in BUDGETS}
    return sets + [f"budget.{name}={value}" for name, value in scaled.items()]


def _bench_options(
    profile_ref: str,
    profile: Profile,
    rate_hz: float,
    frames: int | None,
    duration_s: float | None,
    report: Path | None,
    quiet: bool,
) -> DriveOptions:
    return DriveOptions(
        profile=profile_ref,
        sets=rate_overrides(profile, rate_hz),
        camera="synthetic://",
        port="sim://",
        frames=frames,
        duration_s=duration_s,
        report=report,
        quiet=quiet,
    )


def _max_rate(profile_ref: str, profile: Profile, trial_s: float) -> tuple[float, list[dict[str, float]]]:
    """Double the rate from the profile's until a trial misses a deadline, then bisect. Returns
    the rate and every trial, since on a noisy machine one miss can end the search early."""
    trials: list[dict[str, float]] = []

    def sustains(rate_hz: float) -> bool:
        counter = MissCounter()
        options = _bench_options(profile_ref, profile, rate_hz, None, trial_s, None, True)
        options.observer = counter
        drive(options)
        trials.append({"rate_hz": round(rate_hz, 1), "deadline_misses": counter.misses})
        print(f"bench: {rate_hz:.0f} Hz: {counter.misses} deadline misses in {trial_s:g} s", file=sys.stderr)
        return counter.misses == 0

    good, bad = 0.0, profile.rate_hz
    while sustains(bad):
        good, bad = bad, bad * 2
    while (good == 0.0 and bad >= 1.0) or (good > 0.0 and bad / good > 1 + MAX_RATE_RESOLUTION):
        middle = bad / 2 if good == 0.0 else (good * bad) ** 0.5
        if sustains(middle):
            good = middle
        else:
            bad = middle
    print(f"bench: max rate {good:.0f} Hz (misses at {bad:.0f} Hz)", file=sys.stderr)
    return round(good, 1), trials


class MissCounter:
    """A --max-rate trial only needs to know whether any deadline was missed."""

    misses = 0

    def after_tick(self, loop: ControlLoop) -> None:
        pass

    def report(self, loop: ControlLoop) -> dict[str, Any]:
        self.misses = loop.counters.deadline_misses
        return {}


def _check_matplotlib() -> None:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise ValueError("--plot needs matplotlib: pip install 'navrun[plot]'") from None
