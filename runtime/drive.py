"""`navrun --profile P`: build the loop from the profile and drive until told to stop."""

import contextlib
import logging
import os
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import FrameType
from typing import Any, Protocol

from firmware_bridge.controller_link import check_link_url, link_for
from firmware_bridge.protocol import EstopReason
from profiles import Profile, load_profile
from runtime.build import aim, control_loop, decider_for, load_models, refuse_untrained, warm_up
from runtime.capture.camera import Camera, first_frame
from runtime.decider import Runner
from runtime.events import EventLog
from runtime.goal import recorded_goal
from runtime.loop import ControlLoop
from runtime.pipeline import Pipeline
from runtime.realtime import apply_realtime
from runtime.recording.writer import Recorder
from runtime.report import (
    StatusLine,
    build_report,
    course_line,
    service_status,
    sha256_of,
    summary_line,
    write_report,
)
from runtime.report_publisher import ReportPublisher
from runtime.service.notify import Notifier, Watchdog, watchdog_interval_ns
from runtime.sources.selection import Sources, camera_report, open_sources, port_report
from runtime.sources.sim_port import is_sim_url
from runtime.sources.sim_world import SIM_URI, WorldOptions
from runtime.teleop.decider import NoModel, unprocessed
from runtime.teleop.hand import HandControl, HandOptions
from runtime.web.live import LiveFeed, parse_live
from runtime.web.server import PageControls, WebPage, parse_address, token_for

log = logging.getLogger("navrun")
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
    loop: bool = False  # start a file or folder camera again at its end
    sim: bool = False  # shorthand for --camera sim:// --port sim://: drive the simulated world
    world: WorldOptions = field(default_factory=WorldOptions)
    world_flags: tuple[str, ...] = ()  # the world's options given on the command line, refused without a world
    observer: "TickObserver | None" = None  # navrun bench's per-tick record
    record: Path | None = None  # --record FILE.mcap (runtime/recording/writer.py)
    record_codec: str = "png"
    # The camera and models as the loop gets them, wrapped: navrun faults' faulty driver or model,
    # on purpose. Never from the command line.
    wrap: Callable[[Camera, Runner], tuple[Camera, Runner]] | None = None
    hand: HandOptions | None = None  # navrun teleop: driven by hand, the model only watching
    web: str | None = None  # --web [HOST:]PORT: the page (runtime/web/server.py)
    live: str | None = None  # --live [HOST:]PORT: Foxglove live (runtime/web/live.py)


class TickObserver(Protocol):
    """Sees the loop after each whole tick, on the control thread, and adds to the run report."""

    def after_tick(self, loop: ControlLoop) -> None: ...

    def report(self, loop: ControlLoop) -> dict[str, Any]: ...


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


def camera_phase_ns(camera: Camera, timeout_s: float) -> int:
    """When the camera's frames arrive, from its first frame: the loop's releases are aligned to it.

    A loop whose releases fall just after frame arrival reads each frame within a fraction of a
    millisecond of its capture; an unaligned one reads it up to a whole period old. A camera whose
    rate drifts against the loop's slowly walks out of phase again: docs/latency.md. A frame
    arrives its camera's delivery time after its capture time (a rendered one, after its render),
    give or take its arrival margin.
    """
    return first_frame(camera, timeout_s).t_capture_ns + camera.delivery_ns + camera.arrival_margin_ns


def drive(options: DriveOptions) -> int:
    profile = resolve_profile(options)
    if options.world_flags and profile.camera.uri != SIM_URI:
        raise ValueError(
            f"{', '.join(options.world_flags)}: only the simulated world takes this, and camera "
            f"{profile.camera.uri} is not it; add --sim, or drop it"
        )
    check_link_url(profile.link.url)
    check_writable_folder("--report", options.report)
    check_writable_folder("--record", options.record)
    hand = None if options.hand is None else HandControl(options.hand, profile)
    scripted = options.hand is not None and options.hand.scripted_operator
    if scripted:
        _check_scripted_operator(options, profile)
    web_address = None if options.web is None else parse_address(options.web)
    live_address = None if options.live is None else parse_live(options.live)
    models = None if hand is not None and hand.without_model(options.model) else load_models(profile, options.model)
    if models is not None and hand is None:  # driven by hand, an untrained model may watch: it steers nothing
        refuse_untrained(models, profile, simulated=is_sim_url(profile.link.url))
    # Read before any child process starts, so the world and controller never inherit them.
    notifier = Notifier.from_environment()
    watchdog = Watchdog(notifier, watchdog_interval_ns())
    with contextlib.ExitStack() as stack:
        stack.callback(notifier.close)
        page = None
        if web_address is not None:  # before the world, whose scripted operator drives through it
            page = WebPage(profile, web_address, token_for(profile, web_address[0], dict(os.environ)),
                           PageControls(None if hand is None else hand.panel), options.record is not None)  # fmt: skip
            stack.callback(page.close)
            page.start()  # before realtime, as the recorder: its threads must not inherit SCHED_FIFO
        world = options.world
        if scripted and page is not None:
            world = replace(world, operator=page.operator_url)
        sources = open_sources(stack, profile, world, options.configs, options.sets, options.loop)
        given = sources.goal_image
        goal = recorded_goal(profile, given) if models is None else aim(models, profile, given)
        if models is not None:
            warm_up(models, profile)
        pipeline = None if models is None else models.pipeline
        camera, runner = sources.camera, NoModel() if pipeline is None else pipeline
        if options.wrap is not None:
            camera, runner = options.wrap(camera, runner)
        clock = sources.clock
        link = link_for(profile, sources.url, clock.now_ns)
        link.open()
        stack.callback(link.close)
        sources.keep_in_step(link)
        link.wait_for_controller(STARTUP_TIMEOUT_S, clock.sleep)
        camera.open()
        stack.callback(camera.close)
        observers = [observer for observer in (options.observer,) if observer is not None]
        recorder = None
        if options.record is not None:
            # Closed after the shutdown's safe stop below: writing out the queue never delays it.
            recorder = Recorder(options.record, profile, pipeline, options.record_codec, clock.now_ns, goal)
            stack.callback(recorder.close)
            recorder.start()  # before realtime: a thread started after would inherit SCHED_FIFO
            observers.append(recorder)
        decider = decider_for(profile, runner, unprocessed if models is None else models.preprocess)
        if hand is not None:
            decider = hand.decider_for(decider)
            hand.start(stack, clock)
            observers.append(hand)
        phase_ns = camera_phase_ns(camera, STARTUP_TIMEOUT_S)
        loop = control_loop(profile, camera, phase_ns, clock, link, decider, None if hand is None else hand.panel)
        if page is not None:
            page.attach(lambda: setattr(loop, "stop_requested", True), recorder)  # the page's stop, as SIGINT's
            observers.append(page)
        if live_address is not None:
            live = LiveFeed(profile, live_address, clock.now_ns)
            stack.callback(live.close)
            live.start()
            observers.append(live)
        # On SIGINT, SIGTERM or SIGHUP the next tick commands the safe stop; the loop ends after it.
        stack.callback(link.safe_stop, EstopReason.SHUTDOWN)
        realtime: dict[str, str] = {}  # what apply_realtime did, for the report
        make_report = _report_builder(loop, profile, pipeline, sources, Service(notifier, watchdog), realtime)
        publisher = ReportPublisher(make_report, options.report)
        stack.callback(publisher.close)
        publisher.start()  # before realtime too
        realtime.update(apply_realtime(profile.realtime))

        def request_stop() -> None:
            notifier.stopping()
            loop.stop_requested = True

        # SIGHUP: the terminal that started navrun is gone, so nobody is watching the robot.
        stop_signals = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
        _on_signals(stack, {**dict.fromkeys(stop_signals, request_stop), signal.SIGUSR1: publisher.request})
        # The model is warm, the camera has delivered a frame and the controller has reported.
        notifier.ready(f"driving {profile.name} at {profile.rate_hz:g} Hz")
        _run(loop, options, sources, RunHooks(EventLog(loop), notifier, watchdog, observers))
    report = make_report()
    for observer in observers:  # the recorder's counts are final: it closed with the stack
        report.update(observer.report(loop))
    if sources.world is not None:
        report["sim"] = sources.sim_section
    log.info("%s", summary_line(report))
    if sources.world is not None:
        log.info("%s", course_line(report["sim"]))
    if options.report:
        try:
            write_report(report, options.report)
        except OSError as exc:  # the drive is over and went as it went; only its record is lost
            log.error("could not write the report %s: %s", options.report, exc.strerror or exc)
            return 1
    if camera.ended and camera.error:  # a recording that broke, rather than one that ran to its end
        log.error("the camera failed: %s", camera.error)
        return 1
    return 0


def _check_scripted_operator(options: DriveOptions, profile: Profile) -> None:
    """--sim-operator's needs, before anything starts."""
    if options.web is None or profile.camera.uri != SIM_URI:
        raise ValueError("--sim-operator: the simulated world's expert drives through the page: add --sim and --web")
    if profile.world.kind == "room":
        raise ValueError("--sim-operator: the world's expert follows a course, and a room (world.kind room) has none")


@dataclass
class Service:
    """navrun's side of systemd: the notify socket and the watchdog."""

    notifier: Notifier
    watchdog: Watchdog

    def report(self) -> dict[str, Any]:
        return {"notify": self.notifier.report(), "watchdog_pings": self.watchdog.pings}


def _report_builder(
    loop: ControlLoop,
    profile: Profile,
    pipeline: Pipeline | None,
    sources: Sources,
    service: Service,
    realtime: dict[str, str],
) -> Callable[[], dict[str, Any]]:
    """The run report, now: at the end of the run, or while it runs."""
    models = [
        {
            "name": name,
            "path": str(runner.path),
            "sha256": sha256_of(runner.path),
            "arch": runner.contract.arch,
            "trained": runner.contract.provenance.trained,
        }
        for name, runner in ([] if pipeline is None else pipeline.models)
    ]
    fixed = {
        "profile": profile.name,
        "rate_hz": profile.rate_hz,
        "provider": "none" if pipeline is None else pipeline.last.providers[0],
        # the one that steers; none in teleop before the profile has a model
        "model": {k: v for k, v in models[-1].items() if k != "name"} if models else None,
        "realtime": realtime,
    }
    pipeline_section = {"pipeline": models} if len(models) > 1 else {}
    started = time.monotonic_ns()

    def build() -> dict[str, Any]:
        extra = {**port_report(sources), "camera": camera_report(sources.camera, profile.camera.uri)}
        extra.update(pipeline_section)
        extra["service"] = service.report()
        elapsed_s = (time.monotonic_ns() - started) / 1e9
        return build_report(loop, duration_s=elapsed_s, extra=extra, **fixed)

    return build


def _on_signals(stack: contextlib.ExitStack, actions: dict[signal.Signals, Callable[[], None]]) -> None:
    """Run each action on its signal, until the stack unwinds; Python runs them between bytecodes
    of the main thread, so an action may touch the loop's flags."""

    def handler(signum: int, frame: FrameType | None) -> None:
        actions[signal.Signals(signum)]()

    previous = {s: signal.signal(s, handler) for s in actions}
    stack.callback(lambda: [signal.signal(s, h) for s, h in previous.items()])


def check_writable_folder(option: str, path: Path | None) -> None:
    """A report or recording that cannot be written is found at the start, not after the run."""
    if path is not None and not (path.parent.is_dir() and os.access(path.parent, os.W_OK)):
        raise ValueError(f"{option} {path}: folder {path.parent} does not exist or is not writable")


@dataclass
class RunHooks:
    """What the control thread does between ticks, besides the status line."""

    events: EventLog
    notifier: Notifier
    watchdog: Watchdog
    observers: list[TickObserver]


def _run(loop: ControlLoop, options: DriveOptions, sources: Sources, hooks: RunHooks) -> None:
    world = sources.world
    status = StatusLine(not options.quiet)
    start = time.monotonic_ns()
    end = None if options.duration_s is None else start + round(options.duration_s * 1e9)
    next_status = start + 1_000_000_000
    ticks_then = 0
    try:
        while True:
            loop.tick()
            hooks.watchdog.tick_completed()
            hooks.events.observe()
            status.observe(loop)
            for observer in hooks.observers:
                observer.after_tick(loop)
            now = time.monotonic_ns()
            sources.after_tick(loop.link, loop.last_command, now)
            if loop.supervisor.finished:
                break
            if options.frames is not None and loop.counters.ticks >= options.frames:
                break
            if end is not None and now >= end:
                break
            if now >= next_status:
                fps, ticks_then = float(loop.counters.ticks - ticks_then), loop.counters.ticks
                status.show(loop, (now - start) / 1e9, fps, None if world is None else world.progress)
                hooks.notifier.status(service_status(loop, fps))
                hooks.events.check_late_commands()
                next_status += 1_000_000_000
    finally:
        status.close()
