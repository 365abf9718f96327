"""The tick: capture -> preprocess -> infer -> temporal filter -> actuate, on absolute deadlines.

It knows interfaces only; build.py builds the concrete objects. Every stage is timed in monotonic ns.
The budget policy lives here and in supervisor.py: a stage over its budget is counted, a tick whose
command goes out after release + budget.total_ms is a deadline miss, and the supervisor turns runs
of misses, stale frames, non-finite outputs and link faults into safe stops.
"""

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

from firmware_bridge.controller_link import ControllerLink
from firmware_bridge.link import DriveCommand
from firmware_bridge.protocol import ControllerState, StopReason
from firmware_bridge.ratekeeper import Ratekeeper
from profiles.schema import Budget, Deadline
from runtime.capture.camera import Camera, Frame, FrameSpec
from runtime.decider import Decider, Inference, Runner
from runtime.supervisor import Action, Supervisor, TickStatus
from runtime.timing import LatencyRecord

STAGES = ("capture", "preprocess", "infer", "filter", "actuate")
# wake_up: how late the tick started after its scheduled release (the Ratekeeper's lag).
# telemetry: reading the controller's telemetry, after the command is on the wire, so that it
# delays no command; what it reads is the next tick's news.
SERIES = (*STAGES, "end_to_end", "from_release", "wake_up", "telemetry")
MS = 1_000_000


class OperatorSwitch(Protocol):
    """Driven by hand: whether the operator has armed the robot (runtime/teleop/operator.py)."""

    @property
    def armed_wanted(self) -> bool: ...


@dataclass
class LoopCounters:
    ticks: int = 0
    frames_inferred: int = 0
    deadline_misses: int = 0
    skipped_releases: int = 0
    stale_frames_rejected: int = 0
    malformed_frames: int = 0  # not the profile's shape or dtype
    repeated_frames: int = 0  # a capture time no later than the last frame's: a camera handing out the same frame
    ticks_without_new_frame: int = 0
    nonfinite_outputs: int = 0
    stage_overruns: dict[str, int] = field(default_factory=lambda: dict.fromkeys(STAGES, 0))
    actions: dict[str, int] = field(default_factory=lambda: {a.value: 0 for a in Action})


class ControlLoop:
    def __init__(
        self,
        *,
        camera: Camera,
        decider: Decider,
        link: ControllerLink,
        supervisor: Supervisor,
        budget: Budget,
        deadline: Deadline,
        frame_spec: FrameSpec,
        ratekeeper: Ratekeeper,
        model_budget_ms: dict[str, float] | None = None,
        clock: Callable[[], int] = time.monotonic_ns,
        tick_clock: Callable[[], int] | None = None,
        operator: OperatorSwitch | None = None,
    ) -> None:
        """model_budget_ms: each of the runner's stage_names' share of budget.infer_ms.
        tick_clock: what time passes within a tick is measured on, from the clock's reading at the
        tick's wake-up, if not the clock itself. A lockstep world's clock stands still while navrun
        computes: its latencies and deadline misses are measured and reported in real time, but what
        the tick decides (a frame's age, a miss the supervisor acts on) is judged on the world's
        clock, so that a run repeats whatever the machine's load.
        operator: driven by hand, nothing arms until the operator asks, and the operator's stop is a
        safe stop (runtime/supervisor.py)."""
        self.camera = camera
        self.decider = decider
        self.link = link
        self.supervisor = supervisor
        self.ratekeeper = ratekeeper
        self.clock = clock
        self._tick_clock = tick_clock
        self.operator = operator
        self._woke_ns = self._woke_tick_ns = 0  # the clock and the tick clock at this tick's wake-up
        self.frame_spec = frame_spec
        self.frame_fault = ""  # why the latest rejected frame was rejected ('' if none was)
        runner = decider.runner
        self.model_lines = tuple(f"infer.{name}" for name in runner.stage_names)
        self.stage_lines = (*STAGES, *self.model_lines)
        self.series = (*SERIES, *self.model_lines)
        self.counters = LoopCounters()
        self.counters.stage_overruns.update(dict.fromkeys(self.model_lines, 0))
        self.latency = LatencyRecord(self.series)
        self.last_tick = dict.fromkeys(self.series, -1)  # this tick's samples in ns; -1: not taken this tick
        self._budget_ns = {stage: round(getattr(budget, f"{stage}_ms") * MS) for stage in STAGES}
        shares = model_budget_ms or {}
        unbudgeted = [name for name in runner.stage_names if name not in shares]
        if unbudgeted:
            raise ValueError(f"the pipeline's models {unbudgeted} have no budget_ms")
        self._budget_ns.update({f"infer.{n}": round(shares[n] * MS) for n in runner.stage_names})
        self._total_ns = round(budget.total_ms * MS)
        self._max_age_ns = round(deadline.max_frame_age_ms * MS)
        self._frame: Frame | None = None  # newest frame seen
        self._command_frame: Frame | None = None  # the frame the current filtered class came from
        self._missed = False
        self.stop_requested = False
        self.last_asked: DriveCommand | None = None  # what this tick asked for; None: a safe stop
        self.last_command: DriveCommand | None = None  # what went on the wire this tick
        self.last_confidence = 0.0
        self.last_action = Action.HOLD
        self.last_inference: Inference | None = None  # this tick's; None if it inferred no frame
        self.last_frame: Frame | None = None  # the frame this tick inferred

    @property
    def runner(self) -> Runner:
        return self.decider.runner

    def _record(self, series: str, value_ns: int) -> None:
        self.latency.add(series, value_ns)
        self.last_tick[series] = value_ns

    def _stage(self, name: str, start: int, end: int) -> None:
        self._stage_took(name, end - start)

    def _stage_took(self, name: str, duration: int) -> None:
        self._record(name, duration)
        if duration > self._budget_ns[name]:
            self.counters.stage_overruns[name] += 1

    def _now(self) -> int:
        if self._tick_clock is None:
            return self.clock()
        return self._woke_ns + self._tick_clock() - self._woke_tick_ns

    def _judged(self, measured_ns: int) -> int:
        """The time a decision is made at: when it was measured, or on a held world clock the
        world's time, which computing does not move."""
        return measured_ns if self._tick_clock is None else self._woke_ns

    def tick(self) -> None:
        release, skipped = self.ratekeeper.wait()
        if self._tick_clock is not None:
            self._woke_ns, self._woke_tick_ns = self.clock(), self._tick_clock()
        for series in self.series:
            self.last_tick[series] = -1
        self._record("wake_up", self.ratekeeper.lag_ns)
        frame, captured = self._capture()
        finite, decided = self._perceive(frame, captured)
        action = self.supervisor.decide(self._status(frame, finite, decided, len(skipped)))
        self._act(action)
        sent = self._now()
        self._stage("actuate", decided, sent)
        self._account(action, release, skipped, sent)

    def _capture(self) -> tuple[Frame | None, int]:
        """The newest frame, if there is a new one to act on, and when the capture stage ended."""
        t0 = self._now()
        frame = self._accept(self.camera.read_latest())
        t1 = self._now()
        self._stage("capture", t0, t1)
        if frame is None:
            self.counters.ticks_without_new_frame += 1
        else:
            self._frame = frame
        return frame, t1

    def _perceive(self, frame: Frame | None, captured: int) -> tuple[bool, int]:
        """Infer and filter the frame if it is young enough. Returns whether the model's output was
        finite, and when the filter stage ended: the capture's end, where nothing was inferred."""
        self.last_inference = self.last_frame = None
        if frame is None or not self._young(frame, captured):
            if self._frame is not None and (frame is not None or not self._young(self._frame, captured)):
                self.counters.stale_frames_rejected += 1
            return True, captured
        inference = self.decider.infer(frame.pixels, self._now)
        preprocessed, inferred = inference.preprocessed_ns, inference.inferred_ns
        self.last_confidence = inference.decision.confidence
        finite = inference.filtered is not None
        if finite:
            self._command_frame = frame
        else:
            self.counters.nonfinite_outputs += 1
        self.last_inference, self.last_frame = inference, frame
        filtered = self._now()
        self._stage("preprocess", captured, preprocessed)
        self._stage("infer", preprocessed, inferred)
        for line, took in zip(self.model_lines, self.runner.stage_ns(), strict=True):
            self._stage_took(line, took)
        self._stage("filter", inferred, filtered)
        self.counters.frames_inferred += 1
        return finite, filtered

    def _status(self, frame: Frame | None, finite: bool, decided: int, releases_skipped: int) -> TickStatus:
        """What the supervisor decides on, judged when the command is about to be made."""
        # The command in hand is usable only while the frame it came from is young enough, judged
        # now, just before it is sent, not when the frame was read.
        fresh = (
            self.decider.filtered is not None
            and self._command_frame is not None
            and self._young(self._command_frame, decided)
        )
        link = self.link
        telemetry = link.telemetry
        return TickStatus(
            now_ns=self._judged(decided),
            link_healthy=link.healthy,
            controller_armed=link.controller_state is ControllerState.ARMED,
            controller_reason=None if telemetry is None else StopReason(telemetry.reason),
            needs_arm=link.needs_arm,
            frame_fresh=fresh,
            outputs_finite=finite,
            # A release that never ran is a deadline missed too: a hang of k periods is k misses.
            misses=self._missed + releases_skipped,
            stop_requested=self.stop_requested,
            source_ended=self.camera.end_reason if self.camera.ended and frame is None else "",
            operator_stop=self.operator is not None and not self.operator.armed_wanted,
        )

    def _account(self, action: Action, release: int, skipped: list[int], sent: int) -> None:
        """The sent command's latencies and deadline, and the telemetry poll that follows it."""
        c = self.counters
        if action is Action.DRIVE and self._command_frame is not None:
            self._record("end_to_end", sent - self._command_frame.t_capture_ns)
        self._record("from_release", sent - release)
        for missed_release in skipped:  # releases that never ran: their wait counts too
            self.latency.add("from_release", sent - missed_release)
        self.link.poll()
        self._record("telemetry", self._now() - sent)
        c.skipped_releases += len(skipped)
        # The deadline is the command's. A poll that runs long makes the next tick late, and that
        # tick's from_release counts it. Counted as measured; acted on as judged.
        late = sent > release + self._total_ns
        self._missed = self._judged(sent) > release + self._total_ns
        c.deadline_misses += late + len(skipped)
        c.ticks += 1

    def _young(self, frame: Frame, at_ns: int) -> bool:
        """Whether the frame is young enough to act on, judged at at_ns."""
        return self._judged(at_ns) - frame.t_capture_ns <= self._max_age_ns

    def _accept(self, frame: Frame | None) -> Frame | None:
        """The frame, or None if it must not be acted on: the wrong shape or dtype, or a frame that
        is not newer than the last one (a frozen driver handing out the same buffer). A rejected
        frame is no new frame: a run of them is a fault, as a silent camera is."""
        if frame is None:
            return None
        mismatch = self.frame_spec.mismatch(frame.pixels)
        if mismatch:
            self.counters.malformed_frames += 1
            self.frame_fault = mismatch
            return None
        if self._frame is not None and frame.t_capture_ns <= self._frame.t_capture_ns:
            self.counters.repeated_frames += 1
            self.frame_fault = "the camera delivers the same frame again (its capture time does not advance)"
            return None
        return frame

    def _act(self, action: Action) -> None:
        self.counters.actions[action.value] += 1
        self.last_action = action
        command = self.last_asked = self.decider.command_for(action)
        if command is None:
            self.link.safe_stop()
            self.last_command = None
            return
        if action is Action.ARM:
            self.link.arm()
        self.last_command = self.link.send(command)
