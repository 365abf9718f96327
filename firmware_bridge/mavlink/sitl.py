"""ArduPilot's Rover firmware built for this host (SITL), started in a folder of its own with navrun's
guard script, and a ground station beside navrun that watches it: for the MAVLink tests, the
stop-time and closed-loop trials, and a first try without a vehicle."""

import math
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

from firmware_bridge.mavlink.statustext import ChunkJoiner

SITL_ENV = "NAVRUN_SITL"  # a folder holding ardurover, rover.parm and fast-start.parm
BASE_PORT = 5760  # MAVLink on TCP BASE_PORT + 10 * instance; + 2 is a second MAVLink port
START_TIMEOUT_S = 20.0
# After it says it is ready, the simulated RC receiver starts, and its mode switch puts the rover in
# its switch's mode (MANUAL) about 0.4 s later, as a real transmitter would at power-on.
SETTLE_MS = 1500
ROVER_INITIALISING = 16  # the mode a rover reports until it is ready
# Test-only settings on top of fast-start.parm: the guard script runs.
GUARD_PARAMS = "SCR_ENABLE 1\n"


def sitl_folder(default: Path) -> Path | None:
    """Where the firmware is ($NAVRUN_SITL, else default), or None if it is not on this machine."""
    folder = Path(os.environ.get(SITL_ENV, default))
    return folder if (folder / "ardurover").is_file() else None


class Sitl:
    """One ardurover process: start() returns once its MAVLink port accepts; stop() ends it (SIGTERM)."""

    def __init__(self, folder: Path, instance: int, guard: bool = True, fast_start: bool = True) -> None:
        """fast_start: fast-start.parm's test-only settings (no EKF, no arming checks): armable in
        about 3 s instead of 25 to 45."""
        self.source = folder
        self.instance = instance
        self.guard = guard
        self.fast_start = fast_start
        self.port = BASE_PORT + 10 * instance
        self.workdir = Path(tempfile.mkdtemp(prefix=f"navrun-sitl-{instance}-"))
        self._process: subprocess.Popen[bytes] | None = None

    @property
    def url(self) -> str:
        return f"mavlink:tcp:127.0.0.1:{self.port}"

    @property
    def operator_address(self) -> tuple[str, int]:
        """A second MAVLink port, for a ground station beside navrun."""
        return ("127.0.0.1", self.port + 2)

    def start(self) -> "Sitl":
        for name in ("ardurover", "rover.parm", "fast-start.parm"):
            shutil.copy2(self.source / name, self.workdir / name)
        defaults = ["rover.parm", "fast-start.parm"] if self.fast_start else ["rover.parm"]
        if self.guard:
            scripts = self.workdir / "scripts"
            scripts.mkdir()
            guard = resources.files("firmware_bridge.mavlink").joinpath("navrun_guard.lua")
            (scripts / "navrun_guard.lua").write_bytes(guard.read_bytes())
            (self.workdir / "guard.parm").write_text(GUARD_PARAMS)
            defaults.append("guard.parm")
        command = ["./ardurover", "--model", "rover", "--speedup", "1", "--defaults", ",".join(defaults)]
        command += ["-I", str(self.instance)]
        log = (self.workdir / "ardurover.log").open("wb")
        self._process = subprocess.Popen(command, cwd=self.workdir, stdout=log, stderr=subprocess.STDOUT)
        log.close()
        try:
            self._await_ready(time.monotonic() + START_TIMEOUT_S)
        except BaseException:
            self.stop()
            raise
        return self

    def _await_ready(self, deadline: float) -> None:
        """Until the rover is ready and its RC has settled. The firmware's clock starts only once a
        client connects to its first port, so this is that client, and it leaves it for navrun."""
        from pymavlink import mavutil

        assert self._process is not None
        while True:
            if self._process.poll() is not None:
                raise RuntimeError(
                    f"ardurover exited with {self._process.returncode}; see {self.workdir}/ardurover.log"
                )
            if time.monotonic() > deadline:
                raise RuntimeError(f"ardurover did not get ready within {START_TIMEOUT_S:g} s")
            with socket.socket() as probe:
                if probe.connect_ex(("127.0.0.1", self.port)) == 0:
                    break
            time.sleep(0.05)
        connection = mavutil.mavlink_connection(f"tcp:127.0.0.1:{self.port}", source_system=250, retries=20)
        try:
            ready_ms = None
            while time.monotonic() < deadline:
                message = connection.recv_match(
                    type=["HEARTBEAT", "SYSTEM_TIME", "ATTITUDE"], blocking=True, timeout=0.2
                )
                if message is None:
                    continue
                if message.get_type() == "HEARTBEAT":
                    if ready_ms is None and message.custom_mode != ROVER_INITIALISING:
                        ready_ms = -1  # the next clock reading dates it
                elif ready_ms == -1:
                    ready_ms = message.time_boot_ms
                elif ready_ms is not None and message.time_boot_ms >= ready_ms + SETTLE_MS:
                    return
            raise RuntimeError(f"ardurover did not get ready within {START_TIMEOUT_S:g} s")
        finally:
            connection.close()

    @property
    def pid(self) -> int | None:
        return None if self._process is None else self._process.pid

    def kill(self) -> None:
        """The autopilot dies: SIGKILL, as a power cut would."""
        if self._process is not None:
            self._process.send_signal(signal.SIGKILL)
            self._process.wait()

    def stop(self) -> None:
        if self._process is not None and self._process.poll() is None:
            self._process.terminate()
            try:
                self._process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait()
        shutil.rmtree(self.workdir, ignore_errors=True)


class GroundStation:
    """A MAVLink client on the vehicle's second port, beside navrun: what the vehicle did, as it
    reports it (mode, armed, speed, position, every STATUSTEXT), and the person at the ground
    station or the transmitter (set_mode, disarm, command). For the MAVLink tests and trials."""

    def __init__(self, address: tuple[str, int]) -> None:
        from pymavlink import mavutil

        self.mavlink = mavutil.mavlink
        self.connection = mavutil.mavlink_connection(f"tcp:{address[0]}:{address[1]}", source_system=252)
        self.texts: list[str] = []  # whole texts, joined from their chunks
        self._chunks = ChunkJoiner()
        self.mode = -1
        self.armed = False
        self.speed = 0.0
        self.position = (0.0, 0.0)
        self.params: dict[str, float] = {}  # from PARAM_VALUE
        interval = self.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
        self.command(interval, self.mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20_000)  # 50 Hz
        self.command(interval, self.mavlink.MAVLINK_MSG_ID_HEARTBEAT, 50_000)  # 20 Hz: a mode change in 50 ms

    def command(self, command: int, *params: float) -> None:
        """A COMMAND_LONG to the autopilot (system 1, component 1); missing params are 0."""
        values = [*params, 0, 0, 0, 0, 0, 0, 0][:7]
        self.connection.mav.command_long_send(1, 1, command, 0, *values)

    def set_mode(self, mode: int) -> None:
        self.command(self.mavlink.MAV_CMD_DO_SET_MODE, self.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)

    def set_param(self, name: str, value: float, timeout: float = 2.0) -> None:
        """PARAM_SET, until the vehicle's PARAM_VALUE says it took the value."""
        self.params.pop(name, None)
        self.connection.mav.param_set_send(1, 1, name.encode(), value, self.mavlink.MAV_PARAM_TYPE_REAL32)
        if not self.wait_for(lambda: self.params.get(name) == value, timeout):
            raise RuntimeError(f"the vehicle did not take {name} = {value:g} within {timeout:g} s")

    def disarm(self) -> None:
        self.command(self.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)

    def pump(self, seconds: float = 0.0) -> None:
        """Take in what the vehicle sent: for `seconds`, or what is waiting now if 0."""
        end = time.monotonic() + seconds
        while True:
            message = self.connection.recv_match(blocking=seconds > 0, timeout=0.02)
            if message is not None:
                self._take(message)
            if (message is None and seconds <= 0) or (seconds > 0 and time.monotonic() >= end):
                return

    def wait_for(self, condition: Callable[[], bool], timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.pump(0.02)
            if condition():
                return True
        return False

    def _take(self, message: Any) -> None:
        if message.get_srcSystem() != 1 or message.get_srcComponent() != 1:
            return
        kind = message.get_type()
        if kind == "HEARTBEAT":
            self.mode, self.armed = (
                message.custom_mode,
                bool(message.base_mode & self.mavlink.MAV_MODE_FLAG_SAFETY_ARMED),
            )
        elif kind == "STATUSTEXT":
            now_ns = time.monotonic_ns()
            said = self._chunks.feed(message.severity, message.text, message.id, message.chunk_seq, now_ns)
            self.texts += [text.text for text in said]
        elif kind == "PARAM_VALUE":
            self.params[message.param_id] = message.param_value
        elif kind == "LOCAL_POSITION_NED":
            self.speed = math.hypot(message.vx, message.vy)
            self.position = (message.x, message.y)

    def close(self) -> None:
        self.connection.close()
