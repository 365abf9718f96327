"""Faults injected inside navrun's own process, for `navrun faults`: the camera and the model.

The link's faults are injected on the wire by the simulated controller (docs/protocol.md, section
12), and a vanishing camera by a camera device that goes away (ip_camera.py). What is left has no
wire to cut: a camera driver that hands out the same frame or frames of the wrong shape, and a
model whose outputs are not finite or whose inference overruns. These wrap the real camera and the
real session, so the loop, the supervisor and the link see exactly what they would see in service.

Times count from when the injection's clock is started: the harness starts it once the drive has
settled, the soak at the controller's epoch. Nothing here is reachable from the command line: only
the harness builds an Injection.
"""

import time
from dataclasses import dataclass, field

import numpy as np

from firmware_bridge.faults import Window
from runtime.capture.camera import Camera, Frame
from runtime.decider import Runner


@dataclass(frozen=True)
class Injection:
    frozen: tuple[Window, ...] = ()  # the camera hands out its last frame again, capture time and all
    malformed: tuple[Window, ...] = ()  # colour frames lose their channels; depth frames come as float64
    nonfinite: tuple[Window, ...] = ()  # every model output is NaN, or +Inf, on alternate calls
    overrun: tuple[Window, ...] = ()  # each inference takes overrun_ms longer
    overrun_ms: float = 0.0
    clock: "Clock" = field(default_factory=lambda: Clock(), compare=False)  # what the windows count from

    def wrap(self, camera: Camera, runner: Runner) -> tuple[Camera, Runner]:
        """The camera and the model with these faults."""
        if self.frozen or self.malformed:
            camera = InjectedCamera(camera, self, self.clock)
        if self.nonfinite or self.overrun:
            runner = InjectedRunner(runner, self, self.clock)
        return camera, runner


class Clock:
    """Seconds since start_ns; until it is started, no window is in force."""

    def __init__(self, start_ns: int | None = None) -> None:
        self.start_ns = start_ns

    def start(self, now_ns: int) -> None:
        self.start_ns = now_ns

    def in_any(self, windows: tuple[Window, ...]) -> bool:
        if self.start_ns is None:
            return False
        t_s = (time.monotonic_ns() - self.start_ns) / 1e9
        return any(window.contains(t_s) for window in windows)


class InjectedCamera(Camera):
    def __init__(self, camera: Camera, injection: Injection, clock: Clock) -> None:
        self.inner = camera
        self.injection = injection
        self.clock = clock
        self._last: Frame | None = None

    def open(self) -> None:
        self.inner.open()

    def read_latest(self) -> Frame | None:
        frame = self.inner.read_latest()
        if self.clock.in_any(self.injection.frozen):
            return self._last  # the same frame, every time it is asked for one
        if frame is None:
            return None
        self._last = frame
        if self.clock.in_any(self.injection.malformed):
            pixels = frame.pixels[:, :, 0] if frame.pixels.ndim == 3 else frame.pixels.astype(np.float64)
            return Frame(np.ascontiguousarray(pixels), frame.t_capture_ns, frame.seq, frame.source)
        return frame

    def close(self) -> None:
        self.inner.close()

    @property
    def dropped(self) -> int:  # type: ignore[override]
        return self.inner.dropped

    @property
    def ended(self) -> bool:  # type: ignore[override]
        return self.inner.ended

    @property
    def end_reason(self) -> str:  # type: ignore[override]
        return self.inner.end_reason

    @property
    def error(self) -> str | None:  # type: ignore[override]
        return self.inner.error

    @property
    def reopens(self) -> int:  # type: ignore[override]
        return self.inner.reopens

    @property
    def delivery_ns(self) -> int:  # type: ignore[override]
        return self.inner.delivery_ns

    @property
    def arrival_margin_ns(self) -> int:  # type: ignore[override]
        return self.inner.arrival_margin_ns


class InjectedRunner:
    def __init__(self, runner: Runner, injection: Injection, clock: Clock) -> None:
        self.inner = runner
        self.stage_names = runner.stage_names
        self.injection = injection
        self.clock = clock
        self._calls = 0

    def run(self, tensor: np.ndarray) -> np.ndarray:
        if self.clock.in_any(self.injection.overrun):
            # Busy, as a slow model is: a sleep would hand the CPU to the rest of the process.
            end = time.monotonic_ns() + round(self.injection.overrun_ms * 1e6)
            while time.monotonic_ns() < end:
                pass
        logits = self.inner.run(tensor)
        if self.clock.in_any(self.injection.nonfinite):
            self._calls += 1
            return np.full_like(logits, np.nan if self._calls % 2 else np.inf)
        return logits

    def reset_state(self) -> None:
        self.inner.reset_state()

    def feed_back(self, class_index: int) -> None:
        self.inner.feed_back(class_index)

    def stage_ns(self) -> list[int]:
        return self.inner.stage_ns()
