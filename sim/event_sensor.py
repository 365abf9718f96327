"""An event camera on the simulated robot: the scene rendered every sample period, its events kept
until a frame time hands them out.

A window's events are those before its frame time; any at or after it wait for the next window, so
the runtime can bin [t - ΔT, t) and lose none.
"""

from collections.abc import Callable

import numpy as np

from runtime.capture.event_format import EVENT_DTYPE
from sim.event_camera import MAX_CROSSINGS, EventCamera

SAMPLE_PERIOD_NS = 10_000_000  # 100 renders a second: 5 in a 50 ms window, one per voxel bin


class EventSensor:
    def __init__(
        self,
        render: Callable[[float, float, float], np.ndarray],
        camera: EventCamera,
        sample_period_ns: int = SAMPLE_PERIOD_NS,
    ) -> None:
        self._render = render
        self._camera = camera
        self.sample_period_ns = sample_period_ns
        model = camera.model
        # Every pixel at its most crossings in one sample, far above what a drive gives in a window.
        self.capacity = model.width * model.height * MAX_CROSSINGS
        self.next_sample_ns: int | None = None  # None: sample at the first chance
        self.dropped_events = 0  # beyond the capacity of one window: the oldest go
        self._pending: list[np.ndarray] = []

    def sample(self, x: float, y: float, yaw: float, t_ns: int) -> None:
        self._pending.append(self._camera.events(self._render(x, y, yaw), t_ns))
        self.next_sample_ns = t_ns + self.sample_period_ns

    def take(self, before_ns: int) -> np.ndarray:
        """The events before before_ns not yet handed out, in time order, at most capacity of them."""
        events = np.concatenate(self._pending) if self._pending else np.zeros(0, EVENT_DTYPE)
        split = int(np.searchsorted(events["t"], before_ns))
        self._pending = [events[split:]]
        taken = events[:split]
        if len(taken) > self.capacity:
            self.dropped_events += len(taken) - self.capacity
            taken = taken[-self.capacity :]
        return taken
