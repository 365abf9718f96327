"""`navrun --profile P`: build the loop from the profile and drive until told to stop."""

import contextlib
import dataclasses
import logging
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np

from firmware_bridge.link import LinkConfig, MotorLink
from firmware_bridge.protocol import EstopReason
from profiles import Profile, load_profile
from runtime.actuate import Actuator
from runtime.capture.camera import Camera, first_frame
from runtime.capture.factory import open_camera
from runtime.errors import ContractError
from runtime.filters import MedianFilter
from runtime.infer import ModelRunner, model_path
from runtime.loop import ControlLoop
from runtime.preprocess import preprocessor_for
from runtime.realtime import apply_realtime
from runtime.report import StatusLine, build_report, sha256_of, write_report
from runtime.sim_port import SimPort, is_sim_url
from runtime.sim_world import SIM_URI, SimWorld, WorldOptions, uses_world
from runtime.supervisor import Supervisor
from runtime.timing import Ratekeeper

log = logging.getLogger("navrun")
DEPTH_UNIT = {"bgr8": "mm", "depth16_mm": "mm", "depth32f_m": "m"}
SPIN_NS = 200_000  # busy-wait the last 0.2 ms before each release (see Ratekeeper)
PHASE_AFTER_FRAME_NS = 300_000  # release ticks this long after the camera's frame times
STARTUP_TIMEOUT_S = 3.0  # how long start-up, and `navrun check`, wait for the first frame and telemetry


@dataclass
class DriveOptions:
    profile: str
    configs: list[Path] = field(default_factory=list)
    sets: list[str] = field(default_factory=list)
    camera: str | None = None
    port: str | None = None
    model: str | None = None
    frames: int | None = None
    duration_s: float | None = None
    report: Path | None = None
    quiet: bool = False
    replay: bool = False  # start a file or folder camera again at its end
    sim: bool = False  # shorthand for --camera sim:// --port sim://: drive the simulated world
    world: WorldOptions = field(default_factory=WorldOptions)


def resolve_profile(options: DriveOptions) -> Profile:
    """The profile with its layers; --camera and --port are shorthand for the last --set."""
    sets = list(options.sets)
    if options.sim:
        sets += [f'camera.uri="{SIM_URI}"', 'link.url="sim://"']
    if options.camera:
        sets.append(f'camera.uri="{options.camera}"')
    if options.port:
        sets.append(f'link.url="{options.port}"')
    return load_profile(options.profile, options.configs, sets)


def _zero_frame(profile: Profile) -> np.ndarray:
    camera = profile.camera
    if camera.format == "bgr8":
        return np.zeros((camera.height, camera.width, 3), np.uint8)
    return np.zeros((camera.height, camera.width), np.uint16 if camera.format == "depth16_mm" else np.float32)


def camera_phase_ns(camera: Camera, timeout_s: float) -> int:
    """When the camera's frames arrive, from its first frame: the loop's releases are aligned to it.

    A loop whose releases fall just after frame arrival reads each frame within a fraction of a
    millisecond of its capture; an unaligned one reads it up to a whole period old. A camera whose
    rate drifts against the loop's slowly walks out of phase again: docs/latency.md. A frame
    arrives its camera's delivery time after its capture time: a rendered one, after its render.
    """
    return first_frame(camera, timeout_s).t_capture_ns + camera.delivery_ns + PHASE_AFTER_FRAME_NS


def drive(options: DriveOptions) -> int:
    profile = resolve_profile(options)
    runner = ModelRunner(model_path(profile, options.model), profile)
    sim = is_sim_url(profile.link.url)
    in_world = uses_world(profile.camera.uri, profile.link.url)
    if not runner.contract.provenance.trained:
        if not sim and not profile.model.allow_untrained:
            raise ContractError(
                f"{runner.path} is untrained (its contract says so); refusing to drive {profile.link.url}. "
                "Set model.allow_untrained=true to do it anyway"
            )
        log.warning("model %s is UNTRAINED (its contract says so): its steering means nothing", runner.path.name)
    preprocess = preprocessor_for(runner.contract.preprocess, DEPTH_UNIT[profile.camera.format])
    runner.warm_up(preprocess(_zero_frame(profile)).copy(), profile.model.warmup_runs)

    with contextlib.ExitStack() as stack:
        sources = _open_sources(stack, profile, options, in_world)
        camera, clock = sources.camera, sources.clock
        link = MotorLink(LinkConfig.from_profile(profile, sources.url), clock=clock)
        link.open()
        stack.callback(link.close)
        link.wait_for_controller(STARTUP_TIMEOUT_S)
        camera.open()
        stack.callback(camera.close)
        loop = ControlLoop(
            camera=camera,
            preprocess=preprocess,
            runner=runner,
            median=MedianFilter(profile.filter.window),
            actuator=Actuator(profile.steering.classes_deg, profile.actuation, 1.0 / profile.rate_hz),
            link=link,
            supervisor=Supervisor(profile.deadline),
            budget=profile.budget,
            deadline=profile.deadline,
            ratekeeper=Ratekeeper(
                profile.period_ns,
                clock=clock,
                sleep=sources.sleep,
                # In lockstep the world lives through the wait, so there is nothing to spin for.
                spin_ns=0 if sources.sleep is not time.sleep else SPIN_NS,
                phase_ns=camera_phase_ns(camera, STARTUP_TIMEOUT_S),
            ),
            clock=clock,
            capacity=options.frames or 1 << 18,  # a bounded run keeps every tick
        )
        # On SIGINT/SIGTERM the next tick commands the safe stop; the loop ends after it.
        stack.callback(link.safe_stop, EstopReason.SHUTDOWN)

        def request_stop(signum: int, frame: FrameType | None) -> None:
            loop.stop_requested = True

        previous = {s: signal.signal(s, request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
        stack.callback(lambda: [signal.signal(s, h) for s, h in previous.items()])
        realtime = apply_realtime(profile.realtime)
        elapsed = _run(loop, options, sources)
    extra = {**_port_report(sources), "camera": _camera_report(camera, profile.camera.uri)}
    if sources.world is not None:
        extra["sim"] = sources.sim_section
    report = build_report(
        loop,
        profile=profile.name,
        rate_hz=profile.rate_hz,
        duration_s=elapsed,
        provider=runner.providers[0],
        model={
            "path": str(runner.path),
            "sha256": sha256_of(runner.path),
            "arch": runner.contract.arch,
            "trained": runner.contract.provenance.trained,
        },
        realtime=realtime,
        extra=extra,
    )
    if options.report:
        write_report(report, options.report)
    _summary(report)
    if camera.ended and camera.error:  # a recording that broke, rather than one that ran to its end
        print(f"navrun: the camera failed: {camera.error}", file=sys.stderr)
        return 1
    return 0


@dataclass
class Sources:
    """Where a run's frames come from and its commands go, and the clock they share."""

    camera: Camera
    url: str  # the controller's port
    clock: Callable[[], int] = time.monotonic_ns
    sleep: Callable[[float], None] = time.sleep
    world: SimWorld | None = None
    sim_port: SimPort | None = None
    sim_section: dict[str, Any] = field(default_factory=dict)  # the world's part of the report


def _open_sources(stack: contextlib.ExitStack, profile: Profile, options: DriveOptions, in_world: bool) -> Sources:
    """The simulated world (camera and controller), or a camera and a port, `sim://` or real."""
    url = profile.link.url
    if in_world:
        lockstep = profile.world.lockstep if options.world.lockstep is None else options.world.lockstep
        world_options = dataclasses.replace(options.world, lockstep=lockstep)
        world = SimWorld(profile.source, url, world_options, options.configs, options.sets)
        stack.callback(world.close)
        world.start()
        sources = Sources(world.camera(), world.port, world.now_ns, world.sleep if lockstep else time.sleep, world)
        # Runs after the link's safe stop and close (registered later, so unwound first): the
        # world's history then holds the whole run.
        stack.callback(lambda: sources.sim_section.update(world.stop()))
        return sources
    camera = open_camera(profile.camera, replay=options.replay)
    if not is_sim_url(url):
        return Sources(camera, url)
    sim_port = SimPort(url, profile.source, options.configs, options.sets)
    stack.callback(sim_port.close)
    return Sources(camera, sim_port.start(), sim_port=sim_port)


def _camera_report(camera: Camera, uri: str) -> dict[str, Any]:
    return {"uri": uri, "ended": camera.ended, "error": camera.error, "reopens": camera.reopens}


def _run(loop: ControlLoop, options: DriveOptions, sources: Sources) -> float:
    world, sim_port = sources.world, sources.sim_port
    status = StatusLine(not options.quiet)
    start = time.monotonic_ns()
    end = None if options.duration_s is None else start + round(options.duration_s * 1e9)
    next_status = start + 1_000_000_000
    announced = False
    late_announced = ""
    try:
        while True:
            loop.tick()
            now = time.monotonic_ns()
            if world is not None and loop.last_command is not None:
                world.record_sent(loop.link, loop.last_command)
            if loop.supervisor.finished:
                break
            if loop.supervisor.stopped_because and not announced:
                log.error("stopped, holding: %s", loop.supervisor.stopped_because)
                announced = True
            if options.frames is not None and loop.counters.ticks >= options.frames:
                break
            if end is not None and now >= end:
                break
            if sim_port is not None:
                sim_port.supervise(now)
            if now >= next_status:
                status.show(loop, (now - start) / 1e9, 1.0, None if world is None else world.progress)
                next_status += 1_000_000_000
                late = loop.link.late_cause()
                if late and late != late_announced:
                    log.warning("the controller refuses commands as late: %s", late)
                late_announced = late
    finally:
        status.close()
    return (time.monotonic_ns() - start) / 1e9


def _port_report(sources: Sources) -> dict[str, Any]:
    if sources.world is not None:
        return {"port": {"kind": "world", "url": sources.url}}
    if sources.sim_port is None:
        return {"port": {"kind": "serial", "url": sources.url}}
    return {"port": {"kind": "sim", "url": sources.url, "simulator_restarts": sources.sim_port.restarts}}


def _summary(report: dict[str, Any]) -> None:
    e2e = report["latency_ms"]["end_to_end"]
    print(
        f"navrun {report['profile']}: {report['frames']} ticks in {report['duration_s']:.1f} s "
        f"({report['fps']:.1f} fps), e2e p50 {e2e['p50']} p99 {e2e['p99']} ms, "
        f"deadline misses {report['deadline_misses']}, safe stops {report['safe_stops']}, "
        f"telemetry {report['link']['telemetry_received']}",
        file=sys.stderr,
    )
