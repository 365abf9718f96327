"""The world process: the simulated controller on a pty, the robot it drives, and the camera.

navrun reaches it as it would a robot: commands over the real serial protocol, frames through a
shared-memory frame channel. The robot moves only by what the simulated controller does with the
commands it receives. One loop does everything on the shared clock:
- every millisecond, a controller tick, which reads the pty, applies commands and steps the plant;
- every camera period, a frame rendered at the robot's pose, published with that time.

In lockstep the clock is held from the start, and the world's time passes only when navrun asks
it to skip ahead: the world then lives through the ticks and frames of that time and holds the
clock again. What navrun computes between two requests takes no world time, so a command acts
from the time of the frame it came from, and a run repeats exactly whatever the machine's load
(navrun measures its own latencies on its monotonic clock meanwhile). The models' training
rollouts (export/) step their plants the same way.
"""

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from firmware_bridge.faults import FaultSpec
from firmware_bridge.port_io import await_arrival
from firmware_bridge.ratekeeper import Overrun, Ratekeeper
from firmware_bridge.simulator.controller import TICK_NS, SimulatedController
from firmware_bridge.simulator.history import SimHistory
from firmware_bridge.simulator.plants import plant_for
from profiles import Profile
from runtime.capture.frame_channel import WIRE_WAIT_S, FrameChannel
from sim.body import Body
from sim.course import Result
from sim.course_map import draw_course_map
from sim.scene import Scene, referee_for

if TYPE_CHECKING:  # the vehicle's pose needs pymavlink, the mavlink extra: only a run with a vehicle loads it
    from sim.vehicle_pose import VehiclePose

PATH_STEP_M = 0.1  # the driven path is kept at about this spacing
DELIVERY_WINDOW = 16  # frames whose longest render time the world publishes as its delivery time
# Renders slow down once navrun runs beside the world, and a process can be ready and not yet run.
DELIVERY_FACTOR = 1.25
DELIVERY_MARGIN_NS = 1_000_000
WARMUP_RENDERS = 8  # timed before the first frame, so its delivery time is known
IDLE_WAIT_S = 0.02  # in lockstep, between navrun's requests: how often to look for a stop


@dataclass
class PathPoint:
    x: float
    y: float
    # What the controller was commanding there
    steer_deg: float
    speed_mps: float
    lateral_mps: float


@dataclass
class WorldRun:
    style: str
    lockstep: bool
    path: list[PathPoint] = field(default_factory=list)
    failure_at: tuple[float, float] | None = None
    frames: int = 0
    skipped_frames: int = 0  # frame times passed in lockstep without a render, navrun having slept past them
    late_host_bytes: int = 0  # advances whose host bytes had not all come through the pty in WIRE_WAIT_S
    render_ns: list[int] = field(default_factory=list)


class World:
    def __init__(self, profile: Profile, scene: Scene, style: str, channel: FrameChannel, link_path: Path,
                 lockstep: bool, faults: FaultSpec | None = None, fault_seed: int = 0,
                 history: SimHistory | None = None, vehicle: "VehiclePose | None" = None) -> None:  # fmt: skip
        """vehicle: an autopilot's pose, in place of the simulated controller and its plant (real
        time only: the autopilot keeps its own clock)."""
        self.profile = profile
        self.scene = scene
        self.channel = channel
        if lockstep:  # before the controller boots, so that its clock starts where the world's does
            channel.hold_at(channel.now_ns())
        x, y, yaw = scene.start
        self.vehicle = vehicle
        self.controller: SimulatedController | None = None
        self.body: Body | VehiclePose
        if vehicle is not None:
            self.body = vehicle
        else:
            self.body = Body(plant_for(profile.plant), x, y, yaw)
            self.controller = SimulatedController(profile, link_path, faults, fault_seed, clock=channel.now_ns,
                                                  plant=self.body, history=history)  # fmt: skip
        self.referee = referee_for(profile, scene)
        self.run_record = WorldRun(style, lockstep)
        self.period_ns = round(1e9 / profile.camera.fps)
        # Behind (a slow render), the controller ticks again from then, never in a burst; frames
        # keep their grid, skipping those that passed, as navrun aligns its releases to it. In
        # lockstep the world is never behind.
        self._ticks = Ratekeeper(TICK_NS, overrun=Overrun.REBASE)
        self._frames = Ratekeeper(self.period_ns, overrun=Overrun.SKIP)
        self._stopping = False
        self._start_ns = 0
        self._next_tick_ns = 0
        self._next_frame_ns = 0

    def stop(self) -> None:
        self._stopping = True

    def run(self) -> None:
        """Until stop(); the controller's pty must be open (controller.start())."""
        clock = self.channel.now_ns
        lockstep = self.run_record.lockstep
        self._start_ns = self._next_tick_ns = self._ticks.take(clock())[0]
        self._frames.take(self._start_ns)  # the first frame's release: the start
        if not lockstep:  # navrun aligns to when frames arrive, so say how long they take before the first
            self.run_record.render_ns += [self._timed_render()[1] for _ in range(WARMUP_RENDERS)]
        self._frame(self._start_ns, render=True)  # the frame navrun aligns its releases to
        self._next_frame_ns = self._frames.take(self._start_ns)[0]
        try:
            while not self._stopping:
                target = self.channel.pending_advance()
                if target is not None:
                    self._skip_to(target)
                    continue
                if lockstep:  # nothing happens between navrun's requests
                    self.channel.wait_for_request(IDLE_WAIT_S)
                    continue
                now = clock()
                due = min(self._next_tick_ns, self._next_frame_ns)
                if now >= due:
                    self._tick(now)
                    if now >= self._next_frame_ns:
                        self._frame(now, render=True)
                        self._next_frame_ns = self._frames.take(clock())[0]
                else:
                    self.channel.wait_for_request((due - now) / 1e9)
        finally:
            if self.controller is not None:
                self.controller.close()
            if self.vehicle is not None:
                self.vehicle.close()

    def _skip_to(self, target_ns: int) -> None:
        """Live through every tick and frame up to target_ns, and hold the clock there. The first
        tick reads what navrun wrote before it asked, all of it: navrun says how many bytes it has
        written on the pty, and the world waits until they have come through the kernel's worker.
        It says how many it wrote itself before it answers, for navrun to wait for in turn. Frames
        keep their grid, so they stay aligned with navrun's releases; of several due in one skip,
        only the last is rendered, as navrun reads only the newest."""
        channel = self.channel
        assert self.controller is not None, "lockstep drives the simulated controller only"
        port = self.controller.port
        host_pty, host_written = channel.written("host")
        # Another pty than the one open here: navrun has not yet reconnected to it after a
        # disconnect, and what it wrote on the old one is lost, as on a real unplug.
        if port.is_open and host_pty == port.pty and not await_arrival(port.arrived, host_written, WIRE_WAIT_S):
            self.run_record.late_host_bytes += 1
        while (t := min(self._next_tick_ns, self._next_frame_ns)) <= target_ns and not self._stopping:
            channel.hold_at(t)
            now = channel.now_ns()
            if now >= self._next_tick_ns:
                self._tick(now)
            if now >= self._next_frame_ns:
                self._next_frame_ns = self._frames.take(now)[0]
                self._frame(now, render=self._next_frame_ns > target_ns)
        channel.hold_at(target_ns)
        channel.say_written("world", port.pty, port.bytes_written)
        channel.acknowledge()

    def _tick(self, now: int) -> None:
        sensor = self.scene.event_sensor
        if sensor is not None and (sensor.next_sample_ns is None or now >= sensor.next_sample_ns):
            began = time.perf_counter_ns()
            sensor.sample(self.body.x, self.body.y, self.body.yaw_rad, now)
            self.run_record.render_ns.append(time.perf_counter_ns() - began)
        if self.controller is not None:
            self.controller.step()
        else:
            assert self.vehicle is not None
            self.vehicle.poll()
        self._next_tick_ns = self._ticks.take(now)[0]

    def _frame(self, now: int, render: bool) -> None:
        body, referee, record = self.body, self.referee, self.run_record
        was_running = referee.result is Result.RUNNING
        collided = self.scene.collides(body.x, body.y, self.profile.world.robot_radius_m)
        referee.observe(now - self._start_ns, body.x, body.y, body.yaw_rad, collided)
        last = record.path[-1] if record.path else None
        if was_running and (last is None or np.hypot(body.x - last.x, body.y - last.y) >= PATH_STEP_M):
            record.path.append(PathPoint(body.x, body.y, body.commanded_steer_deg, body.commanded_speed_mps,
                                         body.commanded_lateral_mps))  # fmt: skip
        self.channel.progress = referee.completion
        if was_running and referee.result is not Result.RUNNING:
            if referee.result is not Result.FINISHED:
                record.failure_at = (body.x, body.y)
            self.channel.finish()
        if not render:
            record.skipped_frames += 1
            return
        sensor = self.scene.event_sensor
        if sensor is not None:  # its renders are timed as it samples
            self.channel.publish(sensor.take(before_ns=now), now)
        else:
            pixels, render_ns = self._timed_render()
            record.render_ns.append(render_ns)
            self.channel.publish(pixels, now)
        if not record.lockstep:  # in lockstep the clock stands still while it renders
            slowest = max(record.render_ns[-DELIVERY_WINDOW:])
            self.channel.delivery_ns = round(DELIVERY_FACTOR * slowest) + DELIVERY_MARGIN_NS
        record.frames += 1

    def _timed_render(self) -> tuple[np.ndarray, int]:
        body = self.body
        began = time.perf_counter_ns()
        pixels = self.scene.render(body.x, body.y, body.yaw_rad)
        return pixels, time.perf_counter_ns() - began

    def summary(self) -> dict[str, Any]:
        referee, record = self.referee, self.run_record
        render_ms = np.array(record.render_ns or [0]) / 1e6
        return {
            "world": self.scene.kind,
            "seed": self.scene.seed,
            "style": record.style,
            "lockstep": record.lockstep,
            "course_length_m": round(self.scene.track.length_m, 2),
            "result": referee.result.value,
            "completion": round(referee.completion, 4),
            "collisions": referee.collisions,
            "junctions": len(referee.junctions_m),
            "junctions_reached": referee.junctions_reached,
            "junctions_passed": referee.junctions_passed,
            "distance_m": round(referee.distance_m, 2),
            "mean_abs_heading_error_deg": round(referee.mean_abs_heading_error_deg, 2),
            "time_s": round(referee.judged_ns / 1e9, 2),
            "frames": record.frames,
            "skipped_frames": record.skipped_frames,
            "late_host_bytes": record.late_host_bytes,
            "render_ms": {
                "p50": round(float(np.percentile(render_ms, 50)), 3),
                "p99": round(float(np.percentile(render_ms, 99)), 3),
            },
            # An event camera's events beyond a window's capacity, the oldest, never published
            "dropped_events": None if self.scene.event_sensor is None else self.scene.event_sensor.dropped_events,
            "failure_at": record.failure_at,
            "path": [
                (round(p.x, 3), round(p.y, 3), round(p.steer_deg, 2), round(p.speed_mps, 3), round(p.lateral_mps, 3))
                for p in record.path
            ],
        }

    def save(self, summary_path: Path, map_path: Path) -> None:
        """The summary, and the course's map with the path driven on it."""
        summary = self.summary()
        summary_path.write_text(json.dumps(summary), encoding="utf-8")
        look = Path(summary["style"]).stem
        title = (f"{self.profile.name} seed {summary['seed']} {look}: {summary['result']}, "
                 f"completion {summary['completion']:.2f}")  # fmt: skip
        draw_course_map(self.scene, summary["path"], self.profile, summary["failure_at"], title, map_path)
        if self.controller is not None:
            self.controller.history.close()
