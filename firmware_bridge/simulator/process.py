"""Start the simulated controller as a child process, as `navrun hil` and `navrun bench-link` do."""

import contextlib
import select
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

from firmware_bridge.errors import SimulatorError
from firmware_bridge.faults import FaultSpec, format_fault_spec

START_TIMEOUT_S = 15.0


def simulator_command(profile_ref: str, workdir: Path, faults: FaultSpec, seed: int, epoch_ns: int) -> list[str]:
    """The command line; it writes its history to workdir/history.json when it exits."""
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
        ready, _, _ = select.select([proc.stdout], [], [], START_TIMEOUT_S)
        line = proc.stdout.readline().decode(errors="replace").strip() if ready else ""
        if not line.startswith("PTY "):
            proc.kill()
            proc.wait()
            tail = stderr_path.read_text(errors="replace").strip().splitlines()
            raise SimulatorError(f"simulated controller did not start: {tail[-1] if tail else line or 'no output'}")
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
