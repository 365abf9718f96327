"""Start the simulated controller as a child process, as `navrun hil` and `navrun bench-link` do."""

import contextlib
import select
import signal
import subprocess
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path

from firmware_bridge.errors import SimulatorError
from firmware_bridge.faults import FaultSpec, format_fault_spec
from firmware_bridge.simulator.firmwares import DEFAULT_FIRMWARE

START_TIMEOUT_S = 15.0
HISTORY = "history.jsonl"  # in the workdir of a simulator or world process
GOAL_IMAGE = "goal.png"  # in a world process's workdir: the target view of a world with a goal
COURSE_MAP = "course.png"  # in a world process's workdir, at its end: the course and the path driven on it


def simulator_command(
    profile_ref: str,
    workdir: Path,
    faults: FaultSpec,
    seed: int,
    epoch_ns: int,
    configs: Sequence[Path] = (),
    sets: Sequence[str] = (),
    firmware: str = DEFAULT_FIRMWARE,
) -> list[str]:
    """The command line; it writes its history to workdir/history.jsonl as it runs. The profile's
    override layers go along, so the simulated plant is the one the host was configured for.
    firmware: a name in FIRMWARES, the implementation of the controller it runs."""
    layers = [arg for config in configs for arg in ("--config", str(config))]
    layers += [arg for assignment in sets for arg in ("--set", assignment)]
    return [
        sys.executable, "-m", "firmware_bridge.simulator",
        "--profile", profile_ref,
        "--fault", format_fault_spec(faults),
        "--seed", str(seed),
        "--link", str(workdir / "tty"),
        "--history", str(workdir / HISTORY),
        "--epoch-ns", str(epoch_ns),
        "--firmware", firmware,
        *layers,
    ]  # fmt: skip


class SimulatorProcess:
    """The simulated controller as a child process: start() waits for its 'PTY <path>' line."""

    def __init__(self, command: list[str], workdir: Path) -> None:
        self.command = command
        self.stderr_path = workdir / "sim.stderr"
        self._proc: subprocess.Popen[bytes] | None = None
        self.exit_code: int | None = None  # once stopped

    def start(self) -> str:
        with self.stderr_path.open("wb") as stderr:
            proc = subprocess.Popen(self.command, stdout=subprocess.PIPE, stderr=stderr, stdin=subprocess.DEVNULL)
        self._proc = proc
        assert proc.stdout is not None
        ready, _, _ = select.select([proc.stdout], [], [], START_TIMEOUT_S)
        line = proc.stdout.readline().decode(errors="replace").strip() if ready else ""
        if not line.startswith("PTY "):
            self.stop()
            tail = self.stderr_path.read_text(errors="replace").strip().splitlines()
            last = tail[-1] if tail else line or "no output"
            if self.exit_code == 2:  # it refused its arguments: a configuration error, said in its last line
                raise ValueError(last.partition(": ")[2] or last)
            raise SimulatorError(f"simulated controller did not start: {last}")
        return line[4:]

    @property
    def alive(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    def stop(self) -> None:
        """SIGTERM, so it saves its history; SIGKILL if it does not exit within 10 s."""
        proc = self._proc
        if proc is None:
            return
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        if proc.stdout is not None:
            proc.stdout.close()
        self.exit_code = proc.returncode
        self._proc = None


@contextlib.contextmanager
def spawn_simulator(command: list[str], workdir: Path) -> Iterator[str]:
    """Start the simulated controller as a child process; yields its pty path, SIGTERMs it on exit."""
    process = SimulatorProcess(command, workdir)
    try:
        yield process.start()
    finally:
        process.stop()
