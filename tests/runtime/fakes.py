"""Fakes for the loop's collaborators, passed in through constructors; each records what it saw."""

from dataclasses import dataclass, field, replace

import numpy as np

from firmware_bridge.clock_sync import ClockSync
from firmware_bridge.link import DriveCommand, LinkStats
from firmware_bridge.protocol import NO_AGE, ControllerState, DecodeStats, StopReason, Telemetry
from firmware_bridge.ratekeeper import Ratekeeper
from profiles import load_profile
from runtime.actuate import Actuator
from runtime.capture.camera import Camera, Frame, FrameSpec
from runtime.decider import Decider
from runtime.filters import MedianFilter
from runtime.loop import ControlLoop
from runtime.supervisor import State, Supervisor

MS = 1_000_000
PROFILE = load_profile("spherical")  # 100 Hz, budget total 10 ms, infer 4 ms, max frame age 30 ms


class FakeClock:
    def __init__(self, start_ns: int = 1_000 * MS) -> None:
        self.now = start_ns

    def __call__(self) -> int:
        return self.now

    def advance_ms(self, ms: float) -> None:
        self.now += round(ms * MS)

    def sleep(self, seconds: float) -> None:
        self.now += round(seconds * 1e9)


class FakeCamera(Camera):
    """A new frame on every read unless told otherwise; its capture time is `age_ms` before now."""

    def __init__(self, clock: FakeClock) -> None:
        self.clock = clock
        self.age_ms = 0.5
        self.deliver = True
        self.seq = 0
        self.pixels = np.zeros((4, 4, 3), np.uint8)
        self.frozen_at_ns: int | None = None  # set: every frame has this capture time, as a frozen driver's

    def open(self) -> None:
        pass

    def read_latest(self) -> Frame | None:
        if not self.deliver:
            return None
        self.seq += 1
        t_capture_ns = self.clock.now - round(self.age_ms * MS) if self.frozen_at_ns is None else self.frozen_at_ns
        return Frame(self.pixels, t_capture_ns, self.seq, "fake")

    def close(self) -> None:
        pass


class FakeRunner:
    """Returns logits picking `cls`; each run takes `infer_ms` of fake time; `nan` poisons the output."""

    stage_names: tuple[str, ...] = ()

    def __init__(self, clock: FakeClock, classes: int = 7) -> None:
        self.clock = clock
        self.classes = classes
        self.cls = 3
        self.infer_ms = 1.0
        self.nan = False
        self.calls = 0
        self.resets = 0  # reset_state() calls
        self.fed_back: list[int] = []  # the classes feed_back() was given, in order

    def run(self, tensor: np.ndarray) -> np.ndarray:
        self.calls += 1
        self.clock.advance_ms(self.infer_ms)
        logits = np.zeros((1, self.classes), np.float32)
        logits[0, self.cls] = 5.0
        if self.nan:
            logits[0, 0] = np.nan
        return logits

    def reset_state(self) -> None:
        self.resets += 1

    def feed_back(self, class_index: int) -> None:
        self.fed_back.append(class_index)

    def stage_ns(self) -> list[int]:
        return []


@dataclass
class FakeLink:
    """A link whose health and controller state the test sets; it arms instantly when asked."""

    healthy: bool = True
    controller_state: ControllerState | None = ControllerState.DISARMED
    reason: StopReason = StopReason.POWER_ON  # why the controller is not driving
    synced: bool = True
    arming: bool = False
    sent: list[DriveCommand] = field(default_factory=list)
    calls: list[str] = field(default_factory=list)
    stats: LinkStats = field(default_factory=LinkStats)
    decode_stats: DecodeStats = field(default_factory=DecodeStats)
    arm_succeeds: bool = True
    clock: FakeClock | None = None  # set, with poll_ms, for a poll that takes fake time
    poll_ms: float = 0.0

    @property
    def needs_arm(self) -> bool:
        return (
            self.healthy
            and not self.arming
            and self.controller_state
            in (
                ControllerState.DISARMED,
                ControllerState.FAILSAFE,
            )
        )

    @property
    def telemetry(self) -> Telemetry | None:
        if self.controller_state is None:
            return None
        reason = StopReason.NONE if self.controller_state is ControllerState.ARMED else self.reason
        return Telemetry(self.controller_state, reason, 0, NO_AGE, 0, 0, 0, 0, 0, 0, 0, 0, 0)

    def late_cause(self) -> str:
        return ""

    @property
    def clock_sync(self) -> ClockSync:
        return ClockSync(drift_ppm=0)

    def send(self, command: DriveCommand) -> DriveCommand | None:
        self.calls.append("send")
        self.sent.append(command)
        self.stats.commands_sent += 1
        return command

    def safe_stop(self, reason: int = 1) -> bool:
        self.calls.append("safe_stop")
        self.controller_state = ControllerState.FAILSAFE
        self.reason = StopReason.ESTOP
        return True

    def arm(self) -> None:
        self.calls.append("arm")
        if self.arm_succeeds:
            self.controller_state = ControllerState.ARMED

    def poll(self) -> None:
        self.calls.append("poll")
        if self.clock is not None:
            self.clock.advance_ms(self.poll_ms)

    def counters(self) -> dict[str, int]:
        return {}


def preprocess(pixels: np.ndarray) -> np.ndarray:
    return np.zeros((1, 3, 4, 4), np.float32)


def fake_loop(
    clock: FakeClock, camera: Camera, runner: FakeRunner, link: FakeLink, tick_clock: FakeClock | None = None
) -> ControlLoop:
    """The real loop and supervisor over fakes, with a short policy: 3 misses, 5 ticks to recover."""
    return ControlLoop(
        camera=camera,
        decider=Decider(preprocess, runner, MedianFilter(3), Actuator(PROFILE.steering, PROFILE.actuation, 0.01)),
        link=link,  # type: ignore[arg-type]
        supervisor=Supervisor(
            replace(PROFILE.deadline, miss_limit=3, recover_ticks=5, max_rearms=2, rearm_window_s=10)
        ),
        budget=PROFILE.budget,
        deadline=PROFILE.deadline,
        frame_spec=FrameSpec((4, 4, 3), np.dtype(np.uint8)),
        ratekeeper=Ratekeeper(PROFILE.period_ns, clock=clock, sleep=clock.sleep),
        clock=clock,
        tick_clock=tick_clock,
    )


def run(loop: ControlLoop, ticks: int) -> None:
    for _ in range(ticks):
        loop.tick()


def arm(loop: ControlLoop) -> None:
    run(loop, 2)  # STARTING: the first tick arms, the next sees ARMED
    assert loop.supervisor.state is State.ARMED
