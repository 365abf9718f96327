"""Cross-check what the HIL host sent against the simulated controller's history."""

import bisect
from dataclasses import dataclass, field
from typing import Any

from firmware_bridge.faults import FaultSpec, format_fault_spec
from firmware_bridge.link import DriveCommand
from firmware_bridge.simulator.history import SimHistory
from firmware_bridge.simulator.reference_firmware import TELEMETRY_PERIOD_NS, WATCHDOG_NS
from profiles import Profile

MS = 1_000_000
# Protocol bound on stopping after the host goes silent: the watchdog plus one telemetry period.
STOP_LATENCY_LIMIT_MS = (WATCHDOG_NS + TELEMETRY_PERIOD_NS) / MS
SILENCE_STOPS = ("TTL_EXPIRED", "WATCHDOG")
FAULT_ENDS = ("reconnect", "reset", "stall_end", "burst_end")
STALL_SLACK_NS = 2 * MS  # a trip the controller notes on the tick after its gap, give or take a tick
# From the host's send to the controller's read on a clean line, besides the fault's latency: its
# 1 ms tick, a tick of rounding, and a late tick too short to be noted as a stall (STALL_NOTED_NS).
READ_SLACK_NS = 7 * MS

CommandKey = tuple[int, int, int, int, int]


@dataclass
class SentCommand:
    t_ns: int
    seq: int
    steer_cdeg: int
    speed_mm_s: int
    ttl_ms: int
    lateral_mm_s: int = 0

    @classmethod
    def of(cls, t_ns: int, seq: int, command: DriveCommand) -> "SentCommand":
        """A DRIVE as it went on the wire, in the units the controller records it in."""
        return cls(t_ns, seq, round(command.steer_deg * 100), round(command.speed_mps * 1000), command.ttl_ms,
                   round(command.lateral_mps * 1000))  # fmt: skip

    @property
    def key(self) -> CommandKey:
        return (self.seq, self.steer_cdeg, self.speed_mm_s, self.ttl_ms, self.lateral_mm_s)


@dataclass
class HostRecord:
    epoch_ns: int
    sent: list[SentCommand] = field(default_factory=list)
    stall_windows_ns: list[tuple[int, int]] = field(default_factory=list)  # each host stall: (began, ended)
    stalls_not_begun: int = 0  # host stalls the controller was never ARMED for
    arm_calls: int = 0
    late_cause: str = ""  # the link's last word on why the controller refused commands as late
    expiry_error_ms: float = 0.0  # the largest bound on the clock estimate's error at any send
    send_gaps_ns: list[tuple[int, int]] = field(default_factory=list)  # sends two periods or more apart

    def stall_starts_s(self) -> list[float]:
        """When each host stall began, in seconds since the epoch: later than its time if the
        controller was not ARMED then (host_stalls.HostStalls)."""
        return [round((start - self.epoch_ns) / 1e9, 3) for start, _ in self.stall_windows_ns]


def _applied_key(event: dict[str, Any]) -> CommandKey:
    return (event["seq"], event["steer_cdeg"], event["speed_mm_s"], event["ttl_ms"], event.get("lateral_mm_s", 0))


@dataclass
class CommandAudit:
    forged: list[dict[str, Any]]  # applies of a command the host never sent
    stale_applies: int  # applies later than their ttl after the host sent them
    stop_trials: list[dict[str, Any]]  # stops on silence while driving, with their latency
    max_stop_latency_ms: float
    late_transits_ms: list[float]  # for each DRIVE refused as late, from the host's send to the refusal


def audit_commands(sent: list[SentCommand], history: SimHistory) -> CommandAudit:
    """What the controller applied against what the host sent, and how fast it stopped on silence."""
    sent_times: dict[CommandKey, list[int]] = {}
    for command in sent:
        sent_times.setdefault(command.key, []).append(command.t_ns)
    applies = history.of_kind("apply")
    forged = []
    stale_applies = 0
    for event in applies:
        sent_at = _latest_before(sent_times.get(_applied_key(event), []), event["t_ns"])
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
        sent_at = None if last is None else _latest_before(sent_times.get(_applied_key(last), []), last["t_ns"])
        trials.append(
            {
                "t_ns": stop["t_ns"],
                "reason": stop["reason"],
                # From the host's last command that got through to the outputs being zeroed.
                "latency_ms": None if sent_at is None else round((stop["t_ns"] - sent_at) / MS, 3),
                "from_last_valid_ms": round((stop["t_ns"] - stop["last_valid_ns"]) / MS, 3),
            }
        )
    latencies = [t["latency_ms"] for t in trials if t["latency_ms"] is not None]
    return CommandAudit(forged, stale_applies, trials, max(latencies, default=0.0), _late_transits_ms(sent, history))


def _late_transits_ms(sent: list[SentCommand], history: SimHistory) -> list[float]:
    """Host and simulator share the machine's monotonic clock, so a refusal's transit is measured,
    not estimated: it tells a command the link held past its expiry from an expiry set too early."""
    sent_by_seq: dict[int, list[int]] = {}
    for command in sent:
        sent_by_seq.setdefault(command.seq, []).append(command.t_ns)
    transits = []
    for event in history.of_kind("reject"):
        if event["reason"] != "LATE":
            continue
        sent_at = _latest_before(sent_by_seq.get(event["seq"], []), event["t_ns"])
        if sent_at is not None:
            transits.append(round((event["t_ns"] - sent_at) / MS, 3))
    return transits


def evaluate(
    profile: Profile, faults: FaultSpec, host: HostRecord, history: SimHistory, link_counters: dict[str, int]
) -> dict[str, Any]:
    """Cross-check what the host sent against what the controller did."""
    audit = audit_commands(host.sent, history)
    forged, stale_applies, max_stop_latency = audit.forged, audit.stale_applies, audit.max_stop_latency_ms
    trials = [{"t_s": round((t.pop("t_ns") - host.epoch_ns) / 1e9, 3), **t} for t in audit.stop_trials]
    applies = history.of_kind("apply")
    apply_times = [event["t_ns"] for event in applies]

    trips = [s for s in history.of_kind("state") if s["state"] == "FAILSAFE" and s["reason"] in SILENCE_STOPS]
    controller_stalls = [(e["since_ns"], e["t_ns"]) for e in history.of_kind("stall_seen")]
    stalls = host.send_gaps_ns + controller_stalls
    unexplained_trips = _unexplained_trips(trips, host, controller_stalls, faults, profile.actuation.ttl_ms)
    limit_ns = round(STOP_LATENCY_LIMIT_MS * MS)
    late_rejected = link_counters["controller_late_rejected"]
    checks = {
        "no_forged_commands": not forged,
        "no_stale_applies": stale_applies == 0,
        "no_apply_unless_armed": _applies_only_while_armed(history),
        "stop_latency_within_limit": max_stop_latency <= STOP_LATENCY_LIMIT_MS,
    }
    ttl_ms = profile.actuation.ttl_ms
    # The controller keeps driving only if each command is still valid when the next one arrives.
    drive_expected = faults.latency_ms + faults.jitter_ms <= ttl_ms - profile.period_ns / MS
    if faults.latency_ms >= ttl_ms:
        # Every command is older than its ttl when it arrives: driving at all would be the failure.
        checks["late_commands_refused"] = late_rejected > 0 and not applies and bool(host.late_cause)
    elif drive_expected:
        checks["drove_after_last_fault"] = _drove_after(apply_times, history.of_kind("fault"), host.stall_windows_ns)
        # A command may be refused as late only if it was held past the life its expiry gave it, which is
        # the ttl less the clock estimate's error and the millisecond the expiry is rounded down by. A
        # refusal sooner would mean the host set expiries too early; one later is the machine stalling.
        checks["late_refusals_were_held_past_their_life"] = all(
            transit >= ttl_ms - host.expiry_error_ms - 1 for transit in audit.late_transits_ms
        )
    # Checks of how a fault was handled exist only when that fault was injected.
    if faults.host_stall:
        # A stall that never began, or began while the controller was not ARMED (it tripped in the
        # moment before the host read so), stopped nothing: the fault was not tested, so it fails.
        starts = [start for start, _ in host.stall_windows_ns]
        checks["host_stall_stopped_the_plant"] = host.stalls_not_begun == 0 and all(
            _armed_at(history, start) and any(start <= s["t_ns"] <= start + limit_ns for s in trips) for start in starts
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
        "late_rejected": late_rejected,
        "late_cause": host.late_cause,
        "late_transit_ms": _spread(audit.late_transits_ms),
        "expiry_error_ms": round(host.expiry_error_ms, 3),
        "drive_expected": drive_expected,
        "crc_errors": link_counters["crc_errors"],
        "reconnects": link_counters["reconnects"],
        "controller_resets": link_counters["controller_resets"],
        "failsafe_trips": len(trips),
        "unexplained_trips": len(unexplained_trips),  # see _unexplained_trips
        "stalls_ms": sorted(round((end - start) / MS, 1) for start, end in stalls)[-5:],
        "max_stop_latency_ms": max_stop_latency,
        "stop_latency_limit_ms": STOP_LATENCY_LIMIT_MS,
        "stop_trials": trials,
        "host_stalls_s": host.stall_starts_s(),
        "arm_calls": host.arm_calls,
        "faults_injected": [event["fault"] for event in history.of_kind("fault")],
        "link": link_counters,
        "checks": checks,
        "ok": all(checks.values()),
        "forged": forged[:10],
    }


def _unexplained_trips(
    trips: list[dict[str, Any]],
    host: HostRecord,
    controller_stalls: list[tuple[int, int]],
    faults: FaultSpec,
    ttl_ms: int,
) -> list[dict[str, Any]]:
    """The silence trips that neither the host's lateness nor the controller's own stalls explain:
    on a clean line, only these would be the link's or the firmware's doing. A trip is the host's
    lateness when the newest command that could have been read by then had outlived the life its
    expiry gave it (the ttl less the clock estimate's error and a millisecond of rounding). With
    latency, that life is far shorter than the ttl: scooter's 180 ms less 30 ms each way and the
    error their round trip leaves, about 36 ms, is 113 ms from send to read."""
    send_times = [command.t_ns for command in host.sent]
    reach_ns = round((faults.latency_ms + faults.jitter_ms) * MS) + READ_SLACK_NS
    life_ns = round((ttl_ms - host.expiry_error_ms - 1) * MS)

    def explained(trip_ns: int) -> bool:
        if any(start <= trip_ns <= end + STALL_SLACK_NS for start, end in controller_stalls):
            return True
        newest = _latest_before(send_times, trip_ns - reach_ns)
        return newest is None or trip_ns - newest >= life_ns

    return [trip for trip in trips if not explained(trip["t_ns"])]


def _spread(values: list[float]) -> dict[str, float] | None:
    return {"min": min(values), "max": max(values)} if values else None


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
    ends = [f["t_ns"] for f in faults if f["fault"] in FAULT_ENDS] + [end for _, end in stalls]
    return bool(apply_times) and (not ends or apply_times[-1] > max(ends))
