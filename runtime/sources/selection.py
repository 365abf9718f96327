"""Where a run's frames come from and its commands go: the simulated world, or a camera and a port."""

import contextlib
import dataclasses
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from firmware_bridge.controller_link import ControllerLink
from firmware_bridge.link import DriveCommand
from firmware_bridge.mavlink.url import is_mavlink_url
from profiles import Profile
from runtime.capture.camera import Camera
from runtime.capture.factory import open_camera
from runtime.run_clock import REAL_TIME, RunClock
from runtime.sources.sim_port import SimPort, is_sim_url
from runtime.sources.sim_world import SimWorld, WorldOptions, uses_world


@dataclass
class Sources:
    """Where a run's frames come from and its commands go, and the clock they share."""

    camera: Camera
    url: str  # the controller's port
    clock: RunClock = REAL_TIME
    world: SimWorld | None = None
    sim_port: SimPort | None = None
    sim_section: dict[str, Any] = field(default_factory=dict)  # the world's part of the report
    goal_image: Path | None = None  # the world's target view, which replaces the profile's

    def keep_in_step(self, link: ControllerLink) -> None:
        """A lockstep world keeps the link's pty in step with its time; other sources need nothing."""
        if self.world is not None and self.clock.lockstep:
            self.world.keep_in_step(link)

    def after_tick(self, link: ControllerLink, sent: DriveCommand | None, now_ns: int) -> None:
        """What a simulated source does between ticks: the world notes each DRIVE sent, to check
        that its controller applied nothing else; a simulated port comes back some time after it
        died. A real camera and port do nothing."""
        if self.world is not None and sent is not None:
            self.world.record_sent(link, sent)
        if self.sim_port is not None:
            self.sim_port.supervise(now_ns)


def open_sources(
    stack: contextlib.ExitStack,
    profile: Profile,
    world_options: WorldOptions,
    configs: list[Path],
    sets: list[str],
    loop: bool,
) -> Sources:
    """The simulated world (camera and controller), or a camera and a port, `sim://` or real."""
    url = profile.link.url
    if uses_world(profile.camera.uri, url):
        # An autopilot keeps its own clock: with one, the world runs in real time unless told otherwise.
        default = False if is_mavlink_url(url) else profile.world.lockstep
        lockstep = default if world_options.lockstep is None else world_options.lockstep
        world = SimWorld(profile.source, url, dataclasses.replace(world_options, lockstep=lockstep), configs, sets)
        stack.callback(world.close)
        world.start()
        # The world's clock either way; in lockstep its time passes only as navrun sleeps.
        clock = (
            RunClock(world.now_ns, world.sleep, time.monotonic_ns) if lockstep else RunClock(world.now_ns, time.sleep)
        )
        sources = Sources(world.camera(profile.camera), world.port, clock, world, goal_image=world.goal_image)
        # Runs after the link's safe stop and close (registered later, so unwound first): the
        # world's history then holds the whole run.
        stack.callback(lambda: sources.sim_section.update(world.stop()))
        return sources
    camera = open_camera(profile.camera, loop=loop)
    if not is_sim_url(url):
        return Sources(camera, url)
    sim_port = SimPort(url, profile.source, configs, sets)
    stack.callback(sim_port.close)
    return Sources(camera, sim_port.start(), sim_port=sim_port)


def camera_report(camera: Camera, uri: str) -> dict[str, Any]:
    return {
        "uri": uri,
        "ended": camera.ended,
        "error": camera.error,
        "reopens": camera.reopens,
        "timestamps": camera.timestamps,
    }


def port_report(sources: Sources) -> dict[str, Any]:
    if sources.world is not None:
        return {"port": {"kind": "world", "url": sources.url}}
    if sources.sim_port is None:
        return {"port": {"kind": "serial", "url": sources.url}}
    return {"port": {"kind": "sim", "url": sources.url, "simulator_restarts": sources.sim_port.restarts}}
