"""The loop's side of the page: after a tick, at most page_fps times a second and only while someone
watches, a snapshot of the tick goes into a one-slot mailbox. The control thread copies the frame
(a few hundred kB at most) and numbers; it never encodes, never waits, and never blocks: a newer
snapshot replaces one the page has not taken, which is counted."""

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from runtime.loop import ControlLoop
from runtime.teleop.operator import OperatorPanel


@dataclass(frozen=True)
class Snapshot:
    t_ns: int
    tick: int
    state: str
    action: str
    deadline_misses: int
    safe_stops: int
    link_healthy: bool
    logits: np.ndarray | None  # the model's latest, copied
    model_class: int | None
    steer_deg: float | None  # what went on the wire; None: nothing (a safe stop)
    speed_mps: float | None
    measured_speed_mps: float | None  # the controller's own, from its telemetry
    pixels: np.ndarray | None  # the frame this tick inferred, copied; None if it inferred none
    holder: str  # teleop: the input that drives now, '' if none
    armed_wanted: bool | None  # teleop: the operator's arm switch; None when the network drives


class Mailbox:
    """One slot: put() replaces what is there; take() waits for something new."""

    def __init__(self) -> None:
        self._condition = threading.Condition()
        self._item: Snapshot | None = None
        self.replaced = 0

    def put(self, item: Snapshot) -> None:
        with self._condition:
            self.replaced += self._item is not None
            self._item = item
            self._condition.notify()

    def take(self, timeout_s: float) -> Snapshot | None:
        with self._condition:
            if self._item is None:
                self._condition.wait(timeout_s)
            item, self._item = self._item, None
            return item


class PageFeed:
    """A TickObserver (runtime/drive.py)."""

    def __init__(
        self, page_fps: float, panel: OperatorPanel | None = None, clock: Callable[[], int] = time.monotonic_ns
    ) -> None:
        self.mailbox = Mailbox()
        self.watchers = 0  # set by the server: nothing is copied while nobody watches
        self._period_ns = round(1e9 / page_fps)
        self._next_ns = 0
        self._panel = panel
        self._clock = clock
        self.snapshots = 0

    def after_tick(self, loop: ControlLoop) -> None:
        now = self._clock()
        if self.watchers == 0 or now < self._next_ns:
            return
        frame, inference, command = loop.last_frame, loop.last_inference, loop.last_command
        if frame is None:
            return  # the next tick with a frame shows one
        self._next_ns = max(self._next_ns + self._period_ns, now)  # page_fps on average, whatever the tick rate
        panel = self._panel
        finite = inference is not None and inference.decision.finite
        model_class = inference.decision.class_index if inference is not None and finite else None
        telemetry = loop.link.telemetry
        self.mailbox.put(
            Snapshot(
                t_ns=now,
                tick=loop.counters.ticks - 1,
                state=loop.supervisor.state.value,
                action=loop.last_action.value,
                deadline_misses=loop.counters.deadline_misses,
                safe_stops=loop.supervisor.safe_stops,
                link_healthy=loop.link.healthy,
                logits=None if inference is None else inference.logits[0].copy(),
                model_class=model_class,
                steer_deg=None if command is None else command.steer_deg,
                speed_mps=None if command is None else command.speed_mps,
                measured_speed_mps=None if telemetry is None else telemetry.speed_mm_s / 1000,
                pixels=frame.pixels.copy(),
                holder="" if panel is None else panel.holder(now),
                armed_wanted=None if panel is None else panel.armed_wanted,
            )
        )
        self.snapshots += 1

    def report(self, loop: ControlLoop) -> dict[str, Any]:
        return {"snapshots": self.snapshots, "snapshots_replaced": self.mailbox.replaced}
