"""`navrun hil --port DEV`: checks of a real controller on the bench, from its telemetry alone.

A board keeps no record of what it did, so what the simulated controller's history shows (forged
or stale applies) cannot be checked here. What its telemetry does show, on its own clock:
- that it armed, and drove again after the last host stall;
- how fast it stopped when the host went silent. TELEMETRY's `last_seq_age_ms` is how long before
  it the last host frame arrived, so the first telemetry that reports the stop bounds the stop's
  latency from above, to within one telemetry period, whatever the link's delays.
"""

from dataclasses import dataclass, field, fields
from typing import Any

from firmware_bridge.faults import FaultSpec, format_fault_spec
from firmware_bridge.hil_checks import STOP_LATENCY_LIMIT_MS, HostRecord
from firmware_bridge.protocol import ControllerState, StopReason, Telemetry
from profiles import Profile

MS = 1_000_000
SILENCE_STOPS = (StopReason.TTL_EXPIRED, StopReason.WATCHDOG)
BOARD_FAULTS = ("host_stall",)  # the only faults the host can make; a board's line is what it is


@dataclass
class TelemetryLog:
    """Every TELEMETRY the host accepted, with when it was read (host CLOCK_MONOTONIC ns)."""

    received: list[tuple[int, Telemetry]] = field(default_factory=list)

    def add(self, telemetry: Telemetry, read_ns: int) -> None:
        self.received.append((read_ns, telemetry))


def check_board_faults(faults: FaultSpec) -> None:
    """Raises ValueError naming a fault only the simulated controller can inject."""
    default = FaultSpec()
    wire = [
        f.name
        for f in fields(FaultSpec)
        if f.name not in BOARD_FAULTS and getattr(faults, f.name) != getattr(default, f.name)
    ]
    if wire:
        raise ValueError(
            f"--fault {', '.join(wire)}: only the simulated controller injects these; against --port, "
            "only host_stall=T+D"
        )


def stop_trials(host: HostRecord, log: TelemetryLog) -> list[dict[str, Any]]:
    """For each host stall that began while the board drove: the first telemetry that shows it
    stopped on silence, and the bound on the stop's latency it gives."""
    trials = []
    for start_ns, _end_ns in host.stall_windows_ns:
        before = [t for read_ns, t in log.received if read_ns <= start_ns]
        if not before or before[-1].state != ControllerState.ARMED:
            continue  # not driving when the host went silent: nothing to stop
        after = (t for read_ns, t in log.received if read_ns > start_ns)
        stop = next((t for t in after if t.state != ControllerState.ARMED), None)
        silent = stop is not None and stop.reason in SILENCE_STOPS
        trials.append(
            {
                "t_s": round((start_ns - host.epoch_ns) / 1e9, 3),
                "reason": None if stop is None else StopReason(stop.reason).name,
                # The stop came after the last frame arrived and no later than this telemetry.
                "latency_bound_ms": stop.last_seq_age_ms if silent else None,
            }
        )
    return trials


def evaluate_board(
    profile: Profile, faults: FaultSpec, host: HostRecord, log: TelemetryLog, link_counters: dict[str, int]
) -> dict[str, Any]:
    states = [(read_ns, t.state) for read_ns, t in log.received]
    armed_ns = [read_ns for read_ns, state in states if state == ControllerState.ARMED]
    trials = stop_trials(host, log)
    bounds = [t["latency_bound_ms"] for t in trials]
    checks = {"armed": bool(armed_ns)}
    if faults.host_stall:
        # A stall that never began, or found the board not driving, tested nothing (hil_checks.evaluate).
        checks["host_stall_stopped_the_plant"] = len(trials) == len(faults.host_stall) and all(
            b is not None and b <= STOP_LATENCY_LIMIT_MS for b in bounds
        )
    if host.stall_windows_ns:
        last_end = max(end for _, end in host.stall_windows_ns)
        checks["drove_after_last_fault"] = any(read_ns > last_end for read_ns in armed_ns)
    return {
        "profile": profile.name,
        "rate_hz": profile.rate_hz,
        "fault": format_fault_spec(faults),
        "commands_sent": len(host.sent),
        "telemetry_received": len(log.received),
        "arm_calls": host.arm_calls,
        "late_rejected": link_counters["controller_late_rejected"],
        "late_cause": host.late_cause,
        "crc_errors": link_counters["crc_errors"],
        "reconnects": link_counters["reconnects"],
        "controller_resets": link_counters["controller_resets"],
        "stop_trials": trials,
        "host_stalls_s": host.stall_starts_s(),
        "max_stop_latency_bound_ms": max((b for b in bounds if b is not None), default=None),
        "stop_latency_limit_ms": STOP_LATENCY_LIMIT_MS,
        "link": link_counters,
        "checks": checks,
        "ok": all(checks.values()),
    }
