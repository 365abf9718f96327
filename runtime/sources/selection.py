"""Where a run's frames come from and its commands go: the simulated world, or a camera and a port."""

import contextlib
import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from profiles import Profile
from runtime.capture.camera import Camera
from runtime.capture.factory import open_camera
from runtime.sources.sim_port import SimPort, is_sim_url
from runtime.sources.sim_world import SimWorld, WorldOptions, uses_world


@dataclass
class Sources:
    """Where a run's frames come from and its commands go, and the clock they share."""

    camera: Camera
    url: str  # the controller's port
    clock: Callable[[], int] = time.monotonic_ns
    sleep: Callable[[float], None] = time.sleep
    # What the loop measures time within a tick on, if not the clock: a lockstep world's clock
    # stands still while navrun computes.
    tick_clock: Callable[[], int] | None = None
    world: SimWorld | None = None
    sim_port: SimPort | None = None
    sim_section: dict[str, Any] = field(default_factory=dict)  # the world's part of the report
    goal_image: Path | None = None  # the world's target view, which replaces the profile's

    @property
    def lockstep(self) -> bool:
        """The world's time passes only when navrun sleeps: its clock is held while a tick computes."""
        return self.tick_clock is not None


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
        lockstep = profile.world.lockstep if world_options.lockstep is None else world_options.lockstep
        world = SimWorld(profile.source, url, dataclasses.replace(world_options, lockstep=lockstep), configs, sets)
        stack.callback(world.close)
        world.start()
        sources = Sources(
            world.camera(profile.camera), world.port, world.now_ns, world.sleep if lockstep else time.sleep,
            time.monotonic_ns if lockstep else None, world, goal_image=world.goal_image,
        )  # fmt: skip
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
