"""`navrun bench-link`: how long one DRIVE send and one non-blocking poll take, against the simulator.

A benchmark, not a test: it prints percentiles and asserts nothing. Numbers go in docs/protocol.md.
Calls are paced at the loop rate in two regimes, because a CPU that slept between ticks runs the
next few microseconds of code several times slower than one that stayed busy:
- idle: sleep between calls, as a loop with nothing else to do;
- busy: spin between calls, as a loop whose other stages keep the CPU warm.
"""

import argparse
import json
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from firmware_bridge.faults import FaultSpec
from firmware_bridge.link import DriveCommand, LinkConfig, MotorLink
from firmware_bridge.protocol import Drive, StreamDecoder, encode_frame
from firmware_bridge.simulator.process import simulator_command, spawn_simulator
from profiles import load_profile

HELP = "benchmark MotorLink.send() and poll() over a real pty against the simulated controller"
PERCENTILES = (50, 99, 99.9)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--profile", default="spherical", help="profile whose link settings to use")
    parser.add_argument("--iterations", type=int, default=1000, help="timed calls per regime (default 1000)")
    parser.add_argument("--rate", type=float, default=100.0, help="calls per second, as in the loop (default 100)")
    parser.add_argument("--json", type=Path, help="also write the numbers as JSON")


def _summary(samples_ns: list[int]) -> dict[str, float]:
    us = np.asarray(samples_ns, dtype=np.float64) / 1e3
    values = np.percentile(us, PERCENTILES)
    return {"p50_us": values[0], "p99_us": values[1], "p999_us": values[2], "max_us": float(us.max())}


def _spin(seconds: float) -> None:
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


def _time(call: Callable[[], object]) -> int:
    start = time.perf_counter_ns()
    call()
    return time.perf_counter_ns() - start


def run(args: argparse.Namespace) -> int:
    if args.iterations <= 0 or args.rate <= 0:
        raise ValueError("--iterations and --rate must be positive")
    profile = load_profile(args.profile)
    command = DriveCommand(steer_deg=12.5, speed_mps=0.5, ttl_ms=profile.actuation.ttl_ms)
    results: dict[str, dict[str, float]] = {}

    drive = Drive(1250, 500, 50, 1000)
    frame = encode_frame(drive, 1)
    results["encode_drive"] = _summary([_time(lambda: encode_frame(drive, 1)) for _ in range(20000)])
    decoder = StreamDecoder()
    results["decode_drive"] = _summary([_time(lambda: decoder.feed(frame)) for _ in range(20000)])

    with tempfile.TemporaryDirectory(prefix="navrun-bench-") as tmp:
        sim = simulator_command(args.profile, Path(tmp), FaultSpec(), 0, time.monotonic_ns())
        with (
            spawn_simulator(sim, Path(tmp)) as pty_path,
            MotorLink(LinkConfig.from_profile(profile, pty_path)) as link,
        ):
            link.wait_for_controller()
            link.arm()
            for regime, pause in (("idle", time.sleep), ("busy", _spin)):
                sends, polls = [], []
                for i in range(args.iterations):
                    polls.append(_time(link.poll))
                    sends.append(_time(lambda: link.send(command)))
                    pause(1.0 / args.rate)
                    if i % 100 == 0:
                        print(
                            f"bench-link: {regime} {i}/{args.iterations}",
                            end="\r",
                            file=sys.stderr,
                            flush=True,
                        )
                if not link.healthy:
                    raise RuntimeError("the link was not healthy during the benchmark; numbers discarded")
                results[f"send_drive_{regime}"] = _summary(sends)
                results[f"poll_{regime}"] = _summary(polls)
    print(file=sys.stderr)

    print(f"{'call':17s} {'p50 us':>9s} {'p99 us':>9s} {'p99.9 us':>9s} {'max us':>9s}")
    for name, row in results.items():
        print(f"{name:17s} {row['p50_us']:9.1f} {row['p99_us']:9.1f} {row['p999_us']:9.1f} {row['max_us']:9.1f}")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    return 0
