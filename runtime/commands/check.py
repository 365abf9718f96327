"""`navrun check --profile P`: validate the profile, model, camera and port without driving."""

import argparse
import contextlib
import time

from firmware_bridge.controller_link import link_for
from firmware_bridge.errors import SimulatorError
from firmware_bridge.link import LinkConfig, MotorLink
from firmware_bridge.mavlink.url import is_mavlink_url
from firmware_bridge.protocol import ControllerState
from profiles import Profile
from runtime.build import aim, load_models
from runtime.capture.camera import FrameSpec, first_frame
from runtime.capture.factory import open_camera
from runtime.drive import STARTUP_TIMEOUT_S, DriveOptions, resolve_profile
from runtime.errors import CameraError
from runtime.infer import ModelRunner
from runtime.options import add_profile_arguments
from runtime.preprocess import preprocessor_for
from runtime.sources.sim_port import SimPort, is_sim_url
from runtime.sources.sim_world import SIM_URI, SimWorld, WorldOptions, uses_world

PARAM_WAIT_S = 3.0  # the guard reports itself once a second
HELP = "check the profile, model, camera and port without driving; exits 2 with the reasons"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_profile_arguments(parser, required=True)


def run(args: argparse.Namespace) -> int:
    options = DriveOptions(args.profile, args.config, args.set, args.camera, args.port, args.model)
    profile = resolve_profile(options)  # a bad profile raises: one line, exit 2
    print(f"ok  profile {profile.name} ({profile.source})")
    with contextlib.ExitStack() as stack:
        world = None
        if uses_world(profile.camera.uri, profile.link.url):  # both the camera and the controller
            world = SimWorld(profile.source, profile.link.url, WorldOptions(), options.configs, options.sets)
            stack.callback(world.close)
        checks = (
            ("model", lambda: _check_model(profile, options)),
            ("camera", lambda: _check_world_camera(world, profile) if world else _check_camera(profile)),
            ("port", lambda: _check_port(profile, options, world)),
        )
        problems = []
        for name, check in checks:
            try:
                print(f"ok  {name}: {check()}")
            except Exception as exc:  # every check runs, and each failure is reported on its own line
                problems.append(f"{name}: {exc}")
                print(f"FAIL {name}: {exc}")
    return 2 if problems else 0


def _check_model(profile: Profile, options: DriveOptions) -> str:
    models = load_models(profile, options.model)
    goal = aim(models, profile)
    towards = f", goal {goal.name}" if goal else ""
    pipeline = models.pipeline
    described = ", then ".join(_describe(runner) for _, runner in pipeline.models)
    matches = "contract matches" if len(pipeline.models) == 1 else "contracts match"
    return f"{described}; {matches}{towards}, on {pipeline.last.providers[0]}"


def _describe(runner: ModelRunner) -> str:
    state = "trained" if runner.contract.provenance.trained else "UNTRAINED"
    return f"{runner.path.name}: {runner.contract.arch}, {state}"


def _check_camera(profile: Profile) -> str:
    with open_camera(profile.camera) as camera:
        frame = first_frame(camera, STARTUP_TIMEOUT_S)
    mismatch = FrameSpec.of(profile.camera).mismatch(frame.pixels)
    if mismatch:
        raise CameraError(f"{profile.camera.uri}: {mismatch}")
    preprocessor_for(profile.preprocess, profile.camera.frame_format)(frame.pixels)
    return f"{profile.camera.uri}: frame {frame.pixels.shape} {frame.pixels.dtype}, preprocesses"


def _check_world_camera(world: SimWorld, profile: Profile) -> str:
    world.start()
    with world.camera(profile.camera) as camera:
        frame = first_frame(camera, STARTUP_TIMEOUT_S)
    return f"{SIM_URI}: the simulated world renders {frame.pixels.shape} {frame.pixels.dtype}"


def _check_port(profile: Profile, options: DriveOptions, world: SimWorld | None) -> str:
    url = profile.link.url
    if is_mavlink_url(url):
        return _check_autopilot(profile)
    if world is not None:
        if not world.port:
            raise SimulatorError("the simulated world did not start (see camera)")
        with MotorLink(LinkConfig.from_profile(profile, world.port), clock=world.now_ns) as link:
            telemetry = link.wait_for_controller(STARTUP_TIMEOUT_S)
        return f"the simulated world's controller answers, state {ControllerState(telemetry.state).name}"
    sim = SimPort(url, profile.source, options.configs, options.sets) if is_sim_url(url) else None
    try:
        port = sim.start() if sim else url
        with MotorLink(LinkConfig.from_profile(profile, port)) as link:
            telemetry = link.wait_for_controller(STARTUP_TIMEOUT_S)
        state = ControllerState(telemetry.state).name
        return f"{url}: controller answers, state {state}, uptime {telemetry.uptime_ms} ms"
    finally:
        if sim:
            sim.close()


def _check_autopilot(profile: Profile) -> str:
    """The rover answers, its guard script runs, and its parameters are navrun's."""
    url = profile.link.url
    link = link_for(profile, url)  # a missing mavlink extra is a one-line error here
    from firmware_bridge.mavlink.link import MavlinkLink
    from firmware_bridge.mavlink.vehicle_setup import param_problems, required_params

    assert isinstance(link, MavlinkLink)
    system_id = profile.link.mavlink_system_id
    names = [*required_params(system_id), "NAVR_MAX_MS"]
    with link:
        telemetry = link.wait_for_controller(STARTUP_TIMEOUT_S)
        link.request_params(names)
        deadline = time.monotonic() + PARAM_WAIT_S
        while time.monotonic() < deadline and not (
            set(names) <= set(link.params) and link.view.guard_trips is not None
        ):
            link.poll()
            time.sleep(0.01)
    problems = param_problems(link.params, system_id)
    if link.view.guard_trips is None:
        problems.append("no word from navrun's guard script (NAVR_TRIPS): it is not running")
    if problems:
        raise ValueError(f"{url}: {'; '.join(problems)} (navrun service install writes the script and a .parm)")
    state = ControllerState(telemetry.state).name
    return f"{url}: rover answers, state {state}; the guard runs and its parameters are navrun's"
