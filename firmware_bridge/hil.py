"""Hardware-in-the-loop harness: a MotorLink streams DRIVE at the profile's rate to the simulated
controller over a real pty, under faults, and the two records are checked against each other.
"""

import bisect
import contextlib
import select
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from firmware_bridge.errors import SimulatorError
from firmware_bridge.faults import FaultSpec, format_fault_spec
from firmware_bridge.link import DriveCommand, LinkConfig, MotorLink
from firmware_bridge.protocol import EstopReason
from firmware_bridge.simulator.firmware import TELEMETRY_PERIOD_NS, WATCHDOG_NS
from firmware_bridge.simulator.history import SimHistory
from profiles import Profile, load_profile

MS = 1_000_000
# Protocol bound on stopping after the host goes silent: the watchdog plus one telemetry period.
STOP_LATENCY_LIMIT_MS = (WATCHDOG_NS + TELEMETRY_PERIOD_NS) / MS
SILENCE_STOPS = ("TTL_EXPIRED", "WATCHDOG")


@dataclass
class SentCommand:
    t_ns: int
    seq: int
    steer_cdeg: int
    speed_mm_s: int
    ttl_ms: int

    @property
    def key(self) -> tuple[int, int, int, int]:
        return (self.seq, self.steer_cdeg, self.speed_mm_s, self.ttl_ms)


@dataclass
class HostRecord:
    epoch_ns: int
    sent: list[SentCommand] = field(default_factory=list)
    stall_windows_ns: list[tuple[int, int]] = field(default_factory=list)
    arm_calls: int = 0


def steering_pattern(profile: Profile, tick: int) -> float:
    """A triangle sweep over the profile's classes, a quarter second per class."""
    classes = profile.steering.classes_deg
    hold = max(1, round(profile.rate_hz / 4))
    span = max(1, 2 * len(classes) - 2)
    position = (tick // hold) % span
    return classes[position if position < len(classes) else span - position]


class HostScript:
    """The host side: streams DRIVE on absolute deadlines, re-arms when the link says it must."""

    def __init__(
        self,
        profile: Profile,
        link: MotorLink,
        host_stall: tuple[Any, ...],
        epoch_ns: int,
        progress: Callable[[str], None] | None = None,
    ) -> None:
        self.profile = profile
        self.link = link
        self.host_stall = host_stall
        self.epoch_ns = epoch_ns
        self.progress = progress
        self.record = HostRecord(epoch_ns)

    def run(self, duration_s: float) -> None:
        period = self.profile.period_ns
        end_ns = self.epoch_ns + round(duration_s * 1e9)
        act = self.profile.actuation
        release = time.monotonic_ns()
        tick = 0
        stalled_since: int | None = None
        next_progress = self.epoch_ns + 1_000_000_000
        while release < end_ns:
            now = time.monotonic_ns()
            t_s = (now - self.epoch_ns) / 1e9
            if any(window.contains(t_s) for window in self.host_stall):
                stalled_since = stalled_since or now
            else:
                if stalled_since is not None:
                    self.record.stall_windows_ns.append((stalled_since, now))
                    stalled_since = None
                self._tick(DriveCommand(steering_pattern(self.profile, tick), act.speed_mps, act.ttl_ms), now)
            if self.progress and now >= next_progress:
                next_progress += 1_000_000_000
                self.progress(self._status(t_s))
            tick += 1
            release += period
            delay = release - time.monotonic_ns()
            if delay > 0:
                time.sleep(delay / 1e9)
            else:
                release = time.monotonic_ns()  # fell behind: rebase instead of bursting
        if stalled_since is not None:
            self.record.stall_windows_ns.append((stalled_since, time.monotonic_ns()))

    def _tick(self, command: DriveCommand, now_ns: int) -> None:
        link = self.link
        link.poll()
        if link.needs_arm:
            link.arm()
            self.record.arm_calls += 1
        sent = link.send(command)
        if sent is not None:
            self.record.sent.append(
                SentCommand(
                    now_ns,
                    link.last_sent_seq,
                    round(sent.steer_deg * 100),
                    round(sent.speed_mps * 1000),
                    sent.ttl_ms,
                )
            )

    def _status(self, t_s: float) -> str:
        state = self.link.controller_state
        link = "up" if self.link.healthy else "DOWN"
        controller = state.name if state is not None else "?"
        return (
            f"hil {t_s:5.1f}s  sent {len(self.record.sent):5d}  link {link}"
            f"  controller {controller}  reconnects {self.link.stats.reconnects}"
        )


def run_hil(
    profile_ref: str,
    faults: FaultSpec,
    duration_s: float,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run one HIL session and return its report (see evaluate())."""
    profile = load_profile(profile_ref)
    controller_faults = replace(faults, host_stall=())
    with tempfile.TemporaryDirectory(prefix="navrun-hil-") as tmp:
        history_path = Path(tmp) / "history.json"
        epoch_ns = time.monotonic_ns()
        command = simulator_command(profile_ref, Path(tmp), controller_faults, seed, epoch_ns)
        with spawn_simulator(command, Path(tmp)) as pty_path:
            link = MotorLink(LinkConfig.from_profile(profile, url=pty_path))
            host = HostScript(profile, link, faults.host_stall, epoch_ns, progress)
            with link:
                link.wait_for_controller()
                host.run(duration_s)
                link.safe_stop(EstopReason.SHUTDOWN)
        history = SimHistory.load(history_path)
    report = evaluate(profile, faults, host.record, history, link.counters())
    report.update(duration_s=duration_s, seed=seed)
    return report


def simulator_command(
    profile_ref: str, workdir: Path, faults: FaultSpec, seed: int, epoch_ns: int
) -> list[str]:
    return [
        sys.executable, "-m", "firmware_bridge.simulator",
        "--profile", profile_ref,
        "--fault", format_fault_spec(faults),
        "--seed", str(seed),
        "--link", str(workdir / "tty"),
        "--history", str(workdir / "history.json"),
        "--epoch-ns", str(epoch_ns),
    ]  # fmt: skip


@contextlib.contextmanager
def spawn_simulator(command: list[str], workdir: Path) -> Iterator[str]:
    """Start the simulated controller as a child process; yields its pty path, SIGTERMs it on exit."""
    stderr_path = workdir / "sim.stderr"
    with stderr_path.open("wb") as stderr:
        proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=stderr, stdin=subprocess.DEVNULL)
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 15.0)
        line = proc.stdout.readline().decode(errors="replace").strip() if ready else ""
        if not line.startswith("PTY "):
            proc.kill()
            proc.wait()
            tail = stderr_path.read_text(errors="replace").strip().splitlines()
            raise SimulatorError(
                f"simulated controller did not start: {tail[-1] if tail else line or 'no output'}"
            )
        yield line[4:]
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        proc.stdout.close()


def evaluate(
    profile: Profile, faults: FaultSpec, host: HostRecord, history: SimHistory, link_counters: dict[str, int]
) -> dict[str, Any]:
    """Cross-check what the host sent against what the controller did."""
    sent_times: dict[tuple[int, int, int, int], list[int]] = {}
    for command in host.sent:
        sent_times.setdefault(command.key, []).append(command.t_ns)
    applies = history.of_kind("apply")
    forged = []
    stale_applies = 0
    for event in applies:
        key = (event["seq"], event["steer_cdeg"], event["speed_mm_s"], event["ttl_ms"])
        sent_at = _latest_before(sent_times.get(key, []), event["t_ns"])
        if sent_at is None:
            forged.append(event)
        elif event["t_ns"] - sent_at > event["ttl_ms"] * MS:
            stale_applies += 1

    apply_times = [event["t_ns"] for event in applies]
    trials = []
    for stop in history.of_kind("stop"):
        if stop["reason"] not in SILENCE_STOPS or not stop["was_driving"]:
            continue
        index = bisect.bisect_right(apply_times, stop["t_ns"])
        last = applies[index - 1] if index else None
        key = None if last is None else (last["seq"], last["steer_cdeg"], last["speed_mm_s"], last["ttl_ms"])
        sent_at = None if last is None else _latest_before(sent_times.get(key, []), last["t_ns"])
        trials.append(
            {
                "t_s": round((stop["t_ns"] - host.epoch_ns) / 1e9, 3),
                "reason": stop["reason"],
                # From the host's last command that got through to the outputs being zeroed.
                "latency_ms": None if sent_at is None else round((stop["t_ns"] - sent_at) / MS, 3),
                "from_last_valid_ms": round((stop["t_ns"] - stop["last_valid_ns"]) / MS, 3),
            }
        )
    latencies = [t["latency_ms"] for t in trials if t["latency_ms"] is not None]
    max_stop_latency = max(latencies, default=0.0)

    trips = [s for s in history.of_kind("state") if s["state"] == "FAILSAFE" and s["reason"] in SILENCE_STOPS]
    limit_ns = round(STOP_LATENCY_LIMIT_MS * MS)
    checks = {
        "no_forged_commands": not forged,
        "no_stale_applies": stale_applies == 0,
        "no_apply_unless_armed": _applies_only_while_armed(history),
        "stop_latency_within_limit": max_stop_latency <= STOP_LATENCY_LIMIT_MS,
        "drove_after_last_fault": _drove_after(apply_times, history.of_kind("fault"), host.stall_windows_ns),
    }
    # Checks of how a fault was handled exist only when that fault was injected.
    armed_stalls = [start for start, _ in host.stall_windows_ns if _armed_at(history, start)]
    if armed_stalls:
        checks["host_stall_stopped_the_plant"] = all(
            any(start <= s["t_ns"] <= start + limit_ns for s in trips) for start in armed_stalls
        )
    if faults.disconnect:
        checks["reconnected_after_disconnect"] = link_counters["reconnects"] >= len(faults.disconnect)
    if faults.reset:
        checks["saw_controller_reset"] = link_counters["controller_resets"] >= len(faults.reset)
    return {
        "profile": profile.name,
        "rate_hz": profile.rate_hz,
        "fault": format_fault_spec(faults),
        "commands_sent": len(host.sent),
        "commands_applied": len(applies),
        "forged_commands": len(forged),
        "stale_applies": stale_applies,
        "crc_errors": link_counters["rx_crc_errors"] + link_counters["controller_crc_errors"],
        "reconnects": link_counters["reconnects"],
        "controller_resets": link_counters["controller_resets"],
        "failsafe_trips": len(trips),
        "max_stop_latency_ms": max_stop_latency,
        "stop_latency_limit_ms": STOP_LATENCY_LIMIT_MS,
        "stop_trials": trials,
        "arm_calls": host.arm_calls,
        "faults_injected": [event["fault"] for event in history.of_kind("fault")],
        "link": link_counters,
        "checks": checks,
        "ok": all(checks.values()),
        "forged": forged[:10],
    }


def _latest_before(times: list[int], t_ns: int) -> int | None:
    index = bisect.bisect_right(times, t_ns)
    return times[index - 1] if index else None


def _applies_only_while_armed(history: SimHistory) -> bool:
    armed = False
    for event in history.events:
        if event["kind"] == "state":
            armed = event["state"] == "ARMED"
        elif event["kind"] == "boot":
            armed = False
        elif event["kind"] == "apply" and not armed:
            return False
    return True


def _armed_at(history: SimHistory, t_ns: int) -> bool:
    armed = False
    for event in history.events:
        if event["t_ns"] > t_ns:
            break
        if event["kind"] in ("state", "boot"):
            armed = event.get("state") == "ARMED"
    return armed


def _drove_after(apply_times: list[int], faults: list[dict[str, Any]], stalls: list[tuple[int, int]]) -> bool:
    """Recovery: the controller acted on commands again after the last fault ended."""
    ends = [f["t_ns"] for f in faults if f["fault"] in ("reconnect", "reset", "stall_end")] + [
        e for _, e in stalls
    ]
    return bool(apply_times) and (not ends or apply_times[-1] > max(ends))
