"""ArduPilot's Rover firmware built for this host (SITL), started in a folder of its own with navrun's
guard script, for the MAVLink tests, the stop-time trials and a first try without a vehicle."""

import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from importlib import resources
from pathlib import Path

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
