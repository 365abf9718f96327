"""Hardware-in-the-loop harness: a MotorLink streams DRIVE at the profile's rate to the simulated
controller over a real pty, under faults, and the two records are checked against each other.
"""

import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from firmware_bridge import c_library
from firmware_bridge.board_checks import TelemetryLog, check_board_faults, evaluate_board
from firmware_bridge.errors import FirmwareBuildError, SimulatorError
from firmware_bridge.faults import FaultSpec, Window
from firmware_bridge.hil_checks import HostRecord, SentCommand, evaluate
from firmware_bridge.host_stalls import HostStalls, drives_on_newest
from firmware_bridge.link import DriveCommand, LinkConfig, MotorLink
from firmware_bridge.protocol import EstopReason
from firmware_bridge.ratekeeper import Overrun, Ratekeeper
from firmware_bridge.simulator.firmwares import DEFAULT_FIRMWARE
from firmware_bridge.simulator.history import SimHistory
from firmware_bridge.simulator.process import HISTORY, simulator_command, spawn_simulator
from profiles import Profile, load_profile

STARTUP_TIMEOUT_S = 5.0  # a loaded CI machine can be slow to start the simulator's first telemetry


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
        host_stall: tuple[Window, ...],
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
        stalls = HostStalls(self.host_stall)
        # Rebased when it fell behind, as a host that stalled sends its next command at once
        # rather than a burst of them.
        keeper = Ratekeeper(period, overrun=Overrun.REBASE)
        release, _ = keeper.wait()
        tick = 0
        next_progress = self.epoch_ns + 1_000_000_000
        while release < end_ns:
            now = time.monotonic_ns()
            t_s = (now - self.epoch_ns) / 1e9
            if not stalls.active(now):
                # The stall is judged due on what this poll read, and stamped after the read.
                fresh = self.link.poll()
                now = time.monotonic_ns()
                sent_age = now - self.link.last_sent_ns
                driving = drives_on_newest(fresh, self.link.last_sent_seq, sent_age, act.ttl_ms)
                if not stalls.begin_if_due(now, t_s, driving):
                    self._send(DriveCommand(steering_pattern(self.profile, tick), act.speed_mps, act.ttl_ms))
            if self.progress and now >= next_progress:
                next_progress += 1_000_000_000
                self.progress(self._status(t_s))
            tick += 1
            release, _ = keeper.wait()
        stalls.finish(time.monotonic_ns())
        self.record.stall_windows_ns = stalls.windows_ns
        self.record.stalls_not_begun = stalls.not_begun

    def _send(self, command: DriveCommand) -> None:
        link = self.link
        if link.needs_arm:
            link.arm()
            self.record.arm_calls += 1
        sent = link.send(command)
        self.record.late_cause = link.late_cause() or self.record.late_cause
        if sent is not None:
            if self.record.sent and link.last_sent_ns - self.record.sent[-1].t_ns >= 2 * self.profile.period_ns:
                self.record.send_gaps_ns.append((self.record.sent[-1].t_ns, link.last_sent_ns))
            error_ms = link.clock_sync.error_ms(link.last_sent_ns)
            self.record.expiry_error_ms = max(self.record.expiry_error_ms, error_ms)
            self.record.sent.append(SentCommand.of(link.last_sent_ns, link.last_sent_seq, sent))

    def _status(self, t_s: float) -> str:
        state = self.link.controller_state
        link = ("up" if self.link.synced else "up, no clock sync") if self.link.healthy else "DOWN"
        controller = state.name if state is not None else "?"
        return (
            f"hil {t_s:5.1f}s  sent {len(self.record.sent):5d}  link {link}"
            f"  controller {controller}  reconnects {self.link.stats.reconnects}"
        )


def _build_c_firmware() -> None:
    """Before the fault clock starts: a first build takes a second or more on a busy machine, and
    a simulator still compiling would sleep through the first faults' windows (a disconnect at
    0.8 s then finds no link to break)."""
    try:
        c_library.build()
    except FirmwareBuildError as exc:
        raise SimulatorError(str(exc)) from None


def run_hil(
    profile_ref: str,
    faults: FaultSpec,
    duration_s: float,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
    firmware: str = DEFAULT_FIRMWARE,
    port: str | None = None,
) -> dict[str, Any]:
    """Run one HIL session and return its report (see hil_checks.evaluate). firmware: a name in
    FIRMWARES, the controller implementation the simulator runs. port: a real controller's port
    instead of the simulator, checked from its telemetry (board_checks.evaluate_board)."""
    profile = load_profile(profile_ref)
    if port is not None:
        return _run_on_board(profile, port, faults, duration_s, progress)
    controller_faults = replace(faults, host_stall=())
    if firmware == "c":
        _build_c_firmware()
    with tempfile.TemporaryDirectory(prefix="navrun-hil-") as tmp:
        history_path = Path(tmp) / HISTORY
        epoch_ns = time.monotonic_ns()
        command = simulator_command(profile_ref, Path(tmp), controller_faults, seed, epoch_ns, firmware=firmware)
        with spawn_simulator(command, Path(tmp)) as pty_path:
            link = MotorLink(LinkConfig.from_profile(profile, url=pty_path))
            host = HostScript(profile, link, faults.host_stall, epoch_ns, progress)
            with link:
                link.wait_for_controller(STARTUP_TIMEOUT_S)
                host.run(duration_s)
                link.safe_stop(EstopReason.SHUTDOWN)
        history = SimHistory.load(history_path)
    report = evaluate(profile, faults, host.record, history, link.counters())
    report.update(duration_s=duration_s, seed=seed, firmware=firmware, clock_sync=link.clock_sync.summary())
    return report


def _run_on_board(
    profile: Profile, port: str, faults: FaultSpec, duration_s: float, progress: Callable[[str], None] | None
) -> dict[str, Any]:
    check_board_faults(faults)
    log = TelemetryLog()
    link = MotorLink(LinkConfig.from_profile(profile, url=port), on_telemetry=log.add)
    host = HostScript(profile, link, faults.host_stall, time.monotonic_ns(), progress)
    with link:
        link.wait_for_controller(STARTUP_TIMEOUT_S)
        host.run(duration_s)
        link.safe_stop(EstopReason.SHUTDOWN)
    report = evaluate_board(profile, faults, host.record, log, link.counters())
    report.update(duration_s=duration_s, port=port, clock_sync=link.clock_sync.summary())
    return report
