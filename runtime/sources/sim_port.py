"""--port sim://: the simulated controller as a child process, restarted if it dies.

sim://?fault=SPEC&seed=N passes a fault SPEC (docs/protocol.md) to the simulator. Its pty path is
a symlink that survives restarts, so the link reconnects as it would to a replugged USB device.
"""

import shutil
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from urllib.parse import unquote, urlsplit

from firmware_bridge.faults import FaultSpec, parse_fault_spec
from firmware_bridge.simulator.process import SimulatorProcess, simulator_command

RESTART_AFTER_NS = 500_000_000  # a dead simulator comes back after this long, like a power-cycled controller


def is_sim_url(url: str) -> bool:
    return url.startswith("sim://")


def parse_sim_url(url: str) -> tuple[FaultSpec, int]:
    """The fault SPEC and seed of sim://?fault=SPEC&seed=N; raises ValueError in one line."""
    # Split by hand: form decoding would turn the '+' of 'disconnect=3+1' into a space.
    query = dict(part.partition("=")[::2] for part in urlsplit(url).query.split("&") if part)
    unknown = set(query) - {"fault", "seed"}
    if unknown:
        raise ValueError(f"{url!r}: unknown sim:// option(s) {', '.join(sorted(unknown))}; use fault= and seed=")
    try:
        seed = int(query.get("seed", "0"))
    except ValueError:
        raise ValueError(f"{url!r}: seed must be an integer") from None
    return parse_fault_spec(unquote(query.get("fault", ""))), seed


class SimPort:
    def __init__(self, url: str, profile_ref: str, configs: Sequence[Path] = (), sets: Sequence[str] = ()) -> None:
        faults, seed = parse_sim_url(url)
        self.workdir = Path(tempfile.mkdtemp(prefix="navrun-sim-"))
        command = simulator_command(profile_ref, self.workdir, faults, seed, time.monotonic_ns(), configs, sets)
        self.process = SimulatorProcess(command, self.workdir)
        self.restarts = 0
        self._dead_since_ns: int | None = None
        self.path = ""

    def start(self) -> str:
        self.path = self.process.start()
        return self.path

    def supervise(self, now_ns: int) -> None:
        """Call now and then from the loop: restarts the simulator some time after it died."""
        if self.process.alive:
            self._dead_since_ns = None
            return
        if self._dead_since_ns is None:
            self._dead_since_ns = now_ns
        elif now_ns - self._dead_since_ns >= RESTART_AFTER_NS:
            self.process.stop()
            self.start()
            self.restarts += 1
            self._dead_since_ns = None

    def close(self) -> None:
        self.process.stop()
        shutil.rmtree(self.workdir, ignore_errors=True)
