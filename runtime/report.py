"""The run report (JSON, the contract in ARCHITECTURE.md) and the live status line."""

import hashlib
import json
import sys
from pathlib import Path
from typing import Any, TextIO

from runtime.loop import STAGES, ControlLoop


def sha256_of(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def build_report(
    loop: ControlLoop,
    *,
    profile: str,
    rate_hz: float,
    duration_s: float,
    provider: str,
    model: dict[str, Any],
    realtime: dict[str, str],
    extra: dict[str, Any],
) -> dict[str, Any]:
    c = loop.counters
    stats = loop.link.stats
    return {
        "profile": profile,
        "rate_hz": rate_hz,
        "frames": c.ticks,
        "duration_s": round(duration_s, 3),
        "fps": round(c.ticks / duration_s, 3) if duration_s > 0 else 0.0,
        "provider": provider,
        "model": model,
        "latency_ms": {
            "end_to_end": loop.latency.summary_ms("end_to_end"),
            "from_release": loop.latency.summary_ms("from_release"),
            "stages": {stage: loop.latency.summary_ms(stage) for stage in STAGES},
        },
        "deadline_misses": c.deadline_misses,
        "dropped_frames": loop.camera.dropped,
        "stale_frames_rejected": c.stale_frames_rejected,
        "safe_stops": loop.supervisor.safe_stops,
        "link": {
            "commands_sent": stats.commands_sent,
            "telemetry_received": stats.telemetry_received,
            "crc_errors": loop.link.crc_errors,
            "reconnects": stats.reconnects,
            "late_rejected": stats.controller_late_rejected,
            "late_cause": loop.link.late_cause(),
            "clock_sync": loop.link.clock_sync.summary(),
            "counters": loop.link.counters(),
        },
        "frames_inferred": c.frames_inferred,
        "ticks_without_new_frame": c.ticks_without_new_frame,
        "skipped_releases": c.skipped_releases,
        "nonfinite_outputs": c.nonfinite_outputs,
        "stage_overruns": c.stage_overruns,
        "actions": c.actions,
        "supervisor": {
            "state": loop.supervisor.state.value,
            "stopped_because": loop.supervisor.stopped_because,
            "transitions": list(loop.supervisor.transitions),
        },
        "realtime": realtime,
        **extra,
    }


def write_report(report: dict[str, Any], path: Path) -> None:
    path.write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")


class StatusLine:
    """One line, rewritten in place about once a second, only on a terminal."""

    def __init__(self, enabled: bool, stream: TextIO = sys.stderr) -> None:
        self.enabled = enabled and stream.isatty()
        self.stream = stream
        self._last_ticks = 0

    def show(self, loop: ControlLoop, elapsed_s: float, window_s: float, progress: float | None = None) -> None:
        """progress: how far along its course a simulated robot is, from 0 to 1."""
        if not self.enabled:
            return
        c = loop.counters
        fps = (c.ticks - self._last_ticks) / window_s if window_s > 0 else 0.0
        self._last_ticks = c.ticks
        e2e = loop.latency.summary_ms("end_to_end")
        command = loop.last_command
        steer = f"{command.steer_deg:+.1f} deg {command.speed_mps:.2f} m/s" if command else "-"
        link = _link_status(loop)
        p50 = "-" if e2e["p50"] is None else f"{e2e['p50']:.2f}"
        p99 = "-" if e2e["p99"] is None else f"{e2e['p99']:.2f}"
        self.stream.write(
            f"\r{elapsed_s:7.1f}s  {fps:6.1f} fps  e2e p50 {p50} p99 {p99} ms  misses {c.deadline_misses}"
            f"  link {link}  {_state(loop)} {steer} conf {loop.last_confidence:.2f}"
            + ("" if progress is None else f"  course {100 * progress:5.1f}%")
            + "   "
        )
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")


def _state(loop: ControlLoop) -> str:
    supervisor = loop.supervisor
    if supervisor.stopped_because and not supervisor.finished:
        return f"STOPPED ({supervisor.stopped_because})"
    return f"{supervisor.state.value:9s}"


def _link_status(loop: ControlLoop) -> str:
    """What the link lets the loop do: up, DOWN, waiting for a clock estimate, or why commands are late."""
    link = loop.link
    if not link.healthy:
        return "DOWN"
    if not link.synced:
        return "up, no time sync yet (not driving)"
    late = link.late_cause()
    return f"up, LATE: {late}" if late else "up"
