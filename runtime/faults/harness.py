"""What every fault scenario stands on: the simulated controller on a real pty, with its history,
and navrun driving it, in this process (drive(), so that sent commands can be audited) or as a
child process (for signals, exit codes and start-up errors)."""

import contextlib
import dataclasses
import json
import logging
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from firmware_bridge.faults import parse_fault_spec
from firmware_bridge.hil_checks import CommandAudit, SentCommand, audit_commands
from firmware_bridge.simulator.firmwares import DEFAULT_FIRMWARE
from firmware_bridge.simulator.history import SimHistory
from firmware_bridge.simulator.process import HISTORY, SimulatorProcess, simulator_command
from runtime.drive import DriveOptions, drive
from runtime.faults.inject import Clock, Injection
from runtime.loop import ControlLoop
from runtime.supervisor import State

MS = 1_000_000
NAVRUN = [sys.executable, "-m", "runtime.cli"]
ARMED_FOR_S = 0.5  # a drive is settled once ARMED this long


@dataclass
class Outcome:
    passed: bool
    observed: str
    measurements: dict[str, Any] = field(default_factory=dict)
    applicable: bool = True  # False: this profile has nothing the fault can hit; observed says why

    @classmethod
    def not_applicable(cls, why: str) -> "Outcome":
        return cls(False, why, applicable=False)


@dataclass(frozen=True)
class Scenario:
    name: str
    group: str  # camera, model, link or host
    fault: str
    expected: str
    run: Callable[["Context"], Outcome]
    fast: bool = False  # in the subset CI runs


class Controller:
    """The simulated controller as a child process, with the faults of a SPEC; history() after stop()."""

    def __init__(self, workdir: Path, profile: str, faults: str, firmware: str = DEFAULT_FIRMWARE) -> None:
        self.workdir = workdir
        self.epoch_ns = time.monotonic_ns()  # fault times count from here
        command = simulator_command(profile, workdir, parse_fault_spec(faults), 0, self.epoch_ns, firmware=firmware)
        self.process = SimulatorProcess(command, workdir)
        self.pty = ""

    def start(self) -> "Controller":
        self.pty = self.process.start()
        return self

    def stop(self) -> None:
        self.process.stop()

    def history(self) -> SimHistory:
        return SimHistory.load(self.workdir / HISTORY)

    def at(self, t_s: float) -> int:
        """A fault time of its SPEC, in CLOCK_MONOTONIC ns."""
        return self.epoch_ns + round(t_s * 1e9)


def sent_this_tick(loop: ControlLoop) -> SentCommand | None:
    """The DRIVE the tick put on the wire, as the audit matches it with what the controller applied."""
    command = loop.last_command
    if command is None:
        return None
    return SentCommand.of(loop.link.last_sent_ns, loop.link.last_sent_seq, command)


class DriveWatch:
    """Every DRIVE the loop put on the wire, for the audit against what the controller applied; and
    the moment the drive had been ARMED for ARMED_FOR_S, when the scenario's fault may begin. On a
    loaded machine a drive can stop for a missed deadline before any fault: a fault at a fixed time
    could then find it stopped already, with nothing left to show."""

    def __init__(self, clock: Clock) -> None:
        self.sent: list[SentCommand] = []
        self.clock = clock  # the injected faults' clock: started at that moment
        self.armed = threading.Event()
        self.states_after: list[tuple[int, State]] = []  # after each tick from that moment: when, and the state
        self._armed_since: int | None = None

    def after_tick(self, loop: ControlLoop) -> None:
        sent = sent_this_tick(loop)
        if sent is not None:
            self.sent.append(sent)
        if self.armed.is_set():
            self.states_after.append((time.monotonic_ns(), loop.supervisor.state))
            return
        now = time.monotonic_ns()
        if loop.supervisor.state is not State.ARMED:
            self._armed_since = None
        elif self._armed_since is None:
            self._armed_since = now
        elif now - self._armed_since >= ARMED_FOR_S * 1e9:
            self.clock.start(now)
            self.armed.set()

    def report(self, loop: ControlLoop) -> dict[str, Any]:
        return {}


@dataclass
class DriveRun:
    """An in-process run: its error (if drive() raised), report, log, and the controller's side of it."""

    error: str
    armed_ns: int | None  # when it had been ARMED for ARMED_FOR_S: what injected faults count from
    report: dict[str, Any]
    log: list[str]
    history: SimHistory
    audit: CommandAudit
    states_after: list[tuple[int, State]]  # after each tick from armed_ns on: when, and the supervisor's state

    def stop_tick(self, from_ns: int | None = None) -> tuple[int, float] | None:
        """The first tick ending after from_ns (default armed_ns) after which the supervisor had left
        ARMED (it commands the ESTOP): how many ticks it took, counting that one, and ms from from_ns
        to its end."""
        start = self.armed_ns if from_ns is None else from_ns
        if start is None:
            return None
        after = [(t_ns, state) for t_ns, state in self.states_after if t_ns >= start]
        for n, (t_ns, state) in enumerate(after, 1):
            if state is not State.ARMED:
                return n, round((t_ns - start) / MS, 1)
        return None

    def stops(self) -> list[dict[str, Any]]:
        return self.history.of_kind("stop")

    def applies_after(self, t_ns: int) -> int:
        return sum(e["t_ns"] > t_ns for e in self.history.of_kind("apply"))

    def arms(self) -> int:
        return sum(e["state"] == "ARMED" for e in self.history.of_kind("state"))


class LogCapture(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.INFO)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(record.getMessage())


class Context:
    def __init__(self, profile: str, workdir: Path, firmware: str = DEFAULT_FIRMWARE) -> None:
        """firmware: the implementation the simulated controller runs, a name in FIRMWARES."""
        self.profile = profile
        self.workdir = workdir
        self.firmware = firmware
        self._runs = 0

    def folder(self) -> Path:
        self._runs += 1
        path = self.workdir / f"run{self._runs}"
        path.mkdir()
        return path

    @contextlib.contextmanager
    def controller(self, faults: str = "") -> Iterator[Controller]:
        controller = Controller(self.folder(), self.profile, faults, self.firmware)
        try:
            yield controller.start()
        finally:
            controller.stop()

    def drive(
        self,
        faults: str = "",
        *,
        duration_s: float,
        camera: str = "synthetic://",
        inject: Injection | None = None,
        sets: Sequence[str] = (),
        during: Callable[[Controller, threading.Event], None] | None = None,
    ) -> tuple[DriveRun, Controller]:
        """navrun in this process, against a fresh simulated controller. `inject`'s times, and
        `during` (on a thread beside the drive, to kill a device, say, given an event set at that
        moment) count from when the drive has been ARMED for ARMED_FOR_S."""
        watch = DriveWatch(Clock())
        capture = LogCapture()
        logger = logging.getLogger("navrun")
        logger.addHandler(capture)
        scheduler = _Scheduler()
        with self.controller(faults) as controller:
            report_path = controller.workdir / "report.json"
            options = DriveOptions(
                profile=self.profile,
                sets=list(sets),
                camera=camera,
                port=controller.pty,
                duration_s=duration_s,
                report=report_path,
                quiet=True,
                observer=watch,
                wrap=None if inject is None else dataclasses.replace(inject, clock=watch.clock).wrap,
            )
            error = ""
            helper = threading.Thread(target=during or (lambda *_: None), args=(controller, watch.armed), daemon=True)
            try:
                helper.start()
                drive(options)
            except Exception as exc:  # a scenario may expect drive() to refuse to start
                error = f"{type(exc).__name__}: {exc}"
            finally:
                helper.join()
                logger.removeHandler(capture)
                scheduler.restore()  # drive() applied the profile's SCHED_FIFO to this process
        report = json.loads(report_path.read_text()) if report_path.exists() else {}
        history = controller.history()
        audit = audit_commands(watch.sent, history)
        return DriveRun(
            error, watch.clock.start_ns, report, capture.lines, history, audit, watch.states_after
        ), controller

    def navrun(self, args: Sequence[str], timeout_s: float = 60.0) -> subprocess.CompletedProcess[str]:
        """navrun as a user runs it, to completion."""
        return subprocess.run(
            [*NAVRUN, *args], capture_output=True, text=True, timeout=timeout_s, stdin=subprocess.DEVNULL
        )

    def spawn_navrun(self, args: Sequence[str], stderr_path: Path) -> subprocess.Popen[bytes]:
        with stderr_path.open("wb") as stderr:
            return subprocess.Popen(
                [*NAVRUN, *args], stdout=subprocess.DEVNULL, stderr=stderr, stdin=subprocess.DEVNULL
            )


def wait_for_line(path: Path, text: str, timeout_s: float, times: int = 1) -> bool:
    """Whether text appears in the file, `times` times, within timeout_s (a child's stderr)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists() and path.read_text(errors="replace").count(text) >= times:
            return True
        time.sleep(0.02)
    return False


def one_line(text: str) -> str:
    """The last non-empty line of a child's stderr."""
    lines = [line for line in text.strip().splitlines() if line.strip()]
    return lines[-1] if lines else ""


class _Scheduler:
    """This process's scheduling policy, put back after an in-process drive."""

    def __init__(self) -> None:
        self._policy = os.sched_getscheduler(0)
        self._param = os.sched_getparam(0)

    def restore(self) -> None:
        with contextlib.suppress(OSError):
            os.sched_setscheduler(0, self._policy, self._param)


def temporary_workdir() -> tempfile.TemporaryDirectory[str]:
    return tempfile.TemporaryDirectory(prefix="navrun-faults-")
