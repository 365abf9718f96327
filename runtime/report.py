"""The run report (JSON, the contract in ARCHITECTURE.md) and the live status line."""

import contextlib
import hashlib
import json
import os
import sys
import tempfile
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from runtime.loop import ControlLoop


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
    latency = loop.latency
    stats = loop.link.stats
    vehicle = loop.link.vehicle_section()  # an autopilot's, on MAVLink
    return {
        "profile": profile,
        "rate_hz": rate_hz,
        "frames": c.ticks,
        "duration_s": round(duration_s, 3),
        "fps": round(c.ticks / duration_s, 3) if duration_s > 0 else 0.0,
        "provider": provider,
        "model": model,
        "latency_ms": {
            "end_to_end": latency.summary_ms("end_to_end"),
            "from_release": latency.summary_ms("from_release"),
            "wake_up": latency.summary_ms("wake_up"),
            "telemetry": latency.summary_ms("telemetry"),
            "stages": {stage: latency.summary_ms(stage) for stage in loop.stage_lines},
        },
        "deadline_misses": c.deadline_misses,
        "dropped_frames": loop.camera.dropped,
        "stale_frames_rejected": c.stale_frames_rejected,
        "malformed_frames": c.malformed_frames,
        "repeated_frames": c.repeated_frames,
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
        **({} if vehicle is None else {"vehicle": vehicle}),
        "frames_inferred": c.frames_inferred,
        "ticks_without_new_frame": c.ticks_without_new_frame,
        "skipped_releases": c.skipped_releases,
        "nonfinite_outputs": c.nonfinite_outputs,
        "stage_overruns": c.stage_overruns,
        "actions": c.actions,
        "supervisor": {
            "state": loop.supervisor.state.value,
            "stopped_because": loop.supervisor.stopped_because,
            "transitions": [(state.value, why) for state, why in list(loop.supervisor.transitions)],
        },
        "realtime": realtime,
        **extra,
    }


def write_report(report: dict[str, Any], path: Path) -> None:
    """Atomically: a reader (or a power cut) sees the previous report or this one, never half of one."""
    fd, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(json.dumps(report, indent=2) + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.chmod(temporary, 0o644)  # as a plain write would leave it: mkstemp's file is private
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(temporary)
        raise


def summary_line(report: dict[str, Any]) -> str:
    e2e = report["latency_ms"]["end_to_end"]
    return (
        f"{report['profile']}: {report['frames']} ticks in {report['duration_s']:.1f} s "
        f"({report['fps']:.1f} fps), e2e p50 {e2e['p50']} p99 {e2e['p99']} ms, "
        f"deadline misses {report['deadline_misses']}, safe stops {report['safe_stops']}, "
        f"telemetry {report['link']['telemetry_received']}, {report['supervisor']['state']}"
    )


RESULT_WORDS = {"off_course": "off course", "running": "not over (stopped before its end)"}


def course_line(sim: dict[str, Any]) -> str:
    """How a simulated course went, the run's last line: the world's verdict, not the camera's end."""
    if "result" not in sim:
        return f"course seed {sim.get('seed')}: no result ({sim.get('error', 'the world left none')})"
    junctions = ""
    if sim.get("junctions"):
        junctions = f", junctions passed {sim['junctions_passed']} of {sim['junctions_reached']} reached"
    where = f"map {sim['map']}" if sim.get("map") else "no map written"
    result = RESULT_WORDS.get(sim["result"], sim["result"])
    return (
        f"course seed {sim['seed']}, style {Path(sim['style']).stem}: {result}, "
        f"completion {sim['completion']:.3f}, {sim['collisions']} collision{'' if sim['collisions'] == 1 else 's'}"
        f"{junctions}, "
        f"{sim['distance_m']:.1f} m in {sim['time_s']:.1f} s of world time; {where}"
    )


class StatusLine:
    """One line, rewritten in place about once a second, only on a terminal.

    Its latencies are the last second's, a live view where the report has the whole run. They come
    from a small window of samples, so that showing them costs microseconds between ticks: a
    whole-run summary of one series takes 0.24 ms (on the 2-core development VM).
    """

    WINDOW = 1024  # samples: a second at up to 1 kHz

    def __init__(self, enabled: bool, stream: TextIO = sys.stderr) -> None:
        self.enabled = enabled and stream.isatty()
        self.stream = stream
        self._e2e_ns = np.zeros(self.WINDOW, np.int64)
        self._samples = 0  # since the last show(); the window keeps the newest WINDOW of them

    def observe(self, loop: ControlLoop) -> None:
        """After each tick: keeps its end-to-end latency, if it drove."""
        e2e_ns = loop.last_tick["end_to_end"]
        if self.enabled and e2e_ns >= 0:
            self._e2e_ns[self._samples % self.WINDOW] = e2e_ns
            self._samples += 1

    def show(self, loop: ControlLoop, elapsed_s: float, fps: float, progress: float | None = None) -> None:
        """progress: how far along its course a simulated robot is, from 0 to 1."""
        if not self.enabled:
            return
        c = loop.counters
        window = self._e2e_ns[: min(self._samples, self.WINDOW)]
        self._samples = 0
        p50, p99 = "-", "-"
        if window.size:
            p50, p99 = (f"{ns / 1e6:.2f}" for ns in np.percentile(window, (50, 99)))
        command = loop.last_command
        steer = f"{command.steer_deg:+.1f} deg {command.speed_mps:.2f} m/s" if command else "-"
        link = _link_status(loop)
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


def service_status(loop: ControlLoop, fps: float) -> str:
    """systemd's STATUS= (`systemctl status` shows it): what the loop does, without escape codes."""
    return (
        f"{_state(loop).strip()}, {fps:.1f} fps, {loop.counters.deadline_misses} deadline misses, "
        f"link {_link_status(loop)}"
    )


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
