"""--sim: the simulated world as a child process, which is both the camera and the controller.

It is started as `python -m sim` (the runtime never imports the world itself). Its
controller is reached over its pty like any serial port, and its frames through a shared-memory
frame channel whose clock the whole run then reads, so that `--lockstep` can skip idle time.
"""

import json
import logging
import shutil
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from firmware_bridge.controller_link import ControllerLink
from firmware_bridge.faults import format_fault_spec
from firmware_bridge.hil_checks import SentCommand, audit_commands
from firmware_bridge.link import DriveCommand
from firmware_bridge.mavlink.url import is_mavlink_url, parse_mavlink_url
from firmware_bridge.port_io import await_arrival, pty_number
from firmware_bridge.simulator.history import SimHistory
from firmware_bridge.simulator.process import COURSE_MAP, GOAL_IMAGE, HISTORY, SimulatorProcess
from profiles.schema import Camera as CameraConfig
from runtime.capture.frame_channel import ADVANCE_TIMEOUT_S, WIRE_WAIT_S, FrameChannel
from runtime.capture.world_camera import WorldCamera
from runtime.processes import WORLD
from runtime.sources.sim_port import is_sim_url, parse_sim_url

log = logging.getLogger("navrun")
SIM_URI = "sim://"
# In lockstep, the world's time given to the controller after the run, to act on navrun's last
# commands (its safe stop): the world's time passes only when navrun asks.
SETTLE_NS = 100_000_000
SITL_SECOND_PORT = 2  # SITL serves MAVLink on its TCP port, and again on this port above it


def uses_world(camera_uri: str, link_url: str) -> bool:
    """Whether the run drives the simulated world; raises ValueError if it would with a foreign port.
    An autopilot's port (mavlink:) is no foreign one: the world then renders where it reports itself."""
    if camera_uri != SIM_URI:
        return False
    if not is_sim_url(link_url) and not is_mavlink_url(link_url):
        raise ValueError(
            f"camera {SIM_URI} is the simulated world, which brings its own controller: "
            f"drop --port {link_url}, or give a real --camera"
        )
    return True


def vehicle_pose_address(link_url: str) -> str:
    """Where the world reads an autopilot's pose: SITL's second MAVLink port, beside navrun's."""
    endpoint = parse_mavlink_url(link_url)
    if endpoint.kind != "tcp":
        raise ValueError(
            f"--sim with --port {link_url}: the world reads the vehicle's pose on SITL's second TCP port; "
            "give --port mavlink:tcp:HOST:PORT"
        )
    host, port = endpoint.host_port
    return f"{host}:{port + SITL_SECOND_PORT}"


@dataclass(frozen=True)
class WorldOptions:
    seed: int = 0
    style: str = "default"  # default, alt, or a style file
    lockstep: bool | None = None  # None: the profile's world.lockstep
    length_m: float | None = None  # None: the world's own course length
    operator: str | None = None  # the page's ws:// URL, where the world's expert drives by hand (sim/operator.py)
    map_path: Path | None = None  # where the course's map goes at the end (None: nowhere)


class SimWorld:
    def __init__(
        self, profile_ref: str, link_url: str, options: WorldOptions, configs: list[Path], sets: list[str]
    ) -> None:
        """link_url: sim://, with the fault= and seed= of the controller's line if it has them; or an
        autopilot's mavlink:tcp:..., whose pose the world renders from (real time only)."""
        vehicle = is_mavlink_url(link_url)
        if vehicle and options.lockstep:
            raise ValueError("--lockstep with a MAVLink port: the autopilot keeps its own clock; drop --lockstep")
        faults, fault_seed = parse_sim_url("sim://" if vehicle else link_url)
        self.options = options
        self.workdir = Path(tempfile.mkdtemp(prefix="navrun-world-"))
        command = [
            sys.executable, "-m", WORLD,
            "--profile", profile_ref, "--dir", str(self.workdir),
            "--seed", str(options.seed), "--style", options.style,
            "--fault", format_fault_spec(faults), "--fault-seed", str(fault_seed),
            *(["--lockstep"] if options.lockstep else []),
            *(["--length", str(options.length_m)] if options.length_m else []),
            *(["--operator", options.operator] if options.operator else []),
            *(["--vehicle", vehicle_pose_address(link_url), "--port", link_url] if vehicle else []),
            *[arg for config in configs for arg in ("--config", str(config))],
            *[arg for assignment in sets for arg in ("--set", assignment)],
        ]  # fmt: skip
        self.process = SimulatorProcess(command, self.workdir)
        self.channel: FrameChannel | None = None
        self.port = ""
        self.sent: list[SentCommand] = []
        self._final_ns: int | None = None  # the clock stops with the world
        self._link: ControllerLink | None = None  # the pty kept in step with, in lockstep
        # Advances after which both ends were on the same pty and navrun waited for the world's
        # bytes, and those of them whose bytes did not come through in WIRE_WAIT_S.
        self.in_step_advances = 0
        self.late_world_bytes = 0

    def start(self) -> None:
        """Start the world; raises SimulatorError with its last error line if it does not come up."""
        self.port = self.process.start()
        self.channel = FrameChannel(self.workdir / "frames", writer_alive=lambda: self.process.alive)

    @property
    def goal_image(self) -> Path | None:
        """The target view of a world with a goal, which it wrote before it came up."""
        path = self.workdir / GOAL_IMAGE
        return path if path.exists() else None

    def camera(self, config: CameraConfig) -> WorldCamera:
        """config: the profile's camera section, which says how an event camera's events are binned."""
        assert self.channel is not None
        return WorldCamera(self.channel, lambda: self.process.alive, config)

    def now_ns(self) -> int:
        """The shared clock; after close(), the time it stopped at (the report reads the clock last)."""
        if self.channel is None:
            assert self._final_ns is not None, "the world's clock is read before start()"
            return self._final_ns
        return self.channel.now_ns()

    def keep_in_step(self, link: ControllerLink) -> None:
        """In lockstep, the link's pty is kept in step with the world's time (sleep()), and nothing
        written on it is ever discarded."""
        self._link = link
        link.keep_output()

    def sleep(self, seconds: float) -> None:
        """In lockstep, the world lives through the time instead of navrun waiting for it. A world
        that has hung is stopped, so the run ends on the camera's error rather than in real time.

        Whatever either end wrote on the pty before the other goes on is read there, whatever the
        kernel's worker makes of it: navrun says how many bytes it has written before it asks, and
        waits after the answer until the world's have all come through."""
        channel = self.channel
        assert channel is not None
        wire = None if self._link is None else self._link.wire
        if wire is not None:
            channel.say_written("host", pty_number(wire.tty), wire.written)
        target = channel.now_ns() + round(seconds * 1e9)
        if not channel.advance(target, lambda: self.process.alive):
            if self.process.alive:
                log.error("the simulated world has not answered for %g s: stopping it", ADVANCE_TIMEOUT_S)
                self.process.stop()
            return
        if self._link is not None and wire is not None and not self._await_world_bytes(self._link, wire.tty):
            self.late_world_bytes += 1

    def _await_world_bytes(self, link: ControllerLink, tty: str) -> bool:
        assert self.channel is not None
        world_pty, world_written = self.channel.written("world")
        if pty_number(tty) != world_pty:  # another pty than navrun's: not yet reconnected after a disconnect
            return True
        self.in_step_advances += 1

        def arrived() -> int:
            now = link.wire
            return world_written if now is None else now.arrived  # a port lost ends the wait

        return await_arrival(arrived, world_written, WIRE_WAIT_S)

    @property
    def progress(self) -> float:
        return 0.0 if self.channel is None else self.channel.progress

    def record_sent(self, link: ControllerLink, command: DriveCommand) -> None:
        """A DRIVE the loop just sent, to check the controller applied nothing else (forged_commands)."""
        self.sent.append(SentCommand.of(link.last_sent_ns, link.last_sent_seq, command))

    def stop(self) -> dict[str, Any]:
        """Stop the world; returns the report's sim section (empty if the world left no summary)."""
        if self.options.lockstep and self.channel is not None and self.process.alive:
            self.sleep(SETTLE_NS / 1e9)
        self.process.stop()
        summary_path, history_path = self.workdir / "summary.json", self.workdir / HISTORY
        if not summary_path.exists():
            return {
                "error": "the world process left no summary",
                "seed": self.options.seed,
                "style": self.options.style,
            }
        summary = json.loads(summary_path.read_text(encoding="utf-8"))
        summary["map"] = self._keep_map()
        if not history_path.stat().st_size:  # an autopilot drove: no simulated controller to audit
            return {**summary, "vehicle": "mavlink"}
        audit = audit_commands(self.sent, SimHistory.load(history_path))
        return {
            **summary,
            "in_step_advances": self.in_step_advances,
            "late_world_bytes": self.late_world_bytes,
            "forged_commands": len(audit.forged),
            # None when the controller never had to stop on its own for want of commands.
            "max_stop_latency_ms": audit.max_stop_latency_ms if audit.stop_trials else None,
            "stops_on_silence": len(audit.stop_trials),
        }

    def _keep_map(self) -> str | None:
        """The world's map of the course, copied out of its folder (which close() removes)."""
        drawn, wanted = self.workdir / COURSE_MAP, self.options.map_path
        if wanted is None or not drawn.exists():
            return None
        try:
            wanted.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(drawn, wanted)
        except OSError as exc:  # the drive went as it went; only its picture is lost
            log.error("could not write the course map %s: %s", wanted, exc.strerror or exc)
            return None
        return str(wanted)

    def close(self) -> None:
        self.process.stop()
        if self.channel is not None:
            self._final_ns = self.channel.now_ns()
            self.channel.close()
            self.channel = None
        shutil.rmtree(self.workdir, ignore_errors=True)
