"""A gamepad through Linux evdev: its events become the operator's Intent, on a thread of its own.

The layouts follow the kernel's gamepad mapping (Documentation/input/gamepad.rst), which the
xpad, hid-playstation and hid-nintendo drivers give: the left stick ABS_X/ABS_Y, the right stick
ABS_RX/ABS_RY, the analog triggers ABS_Z/ABS_RZ, the shoulder buttons BTN_TL/BTN_TR, and
BTN_START/BTN_SELECT. Each axis is scaled by the range the device reports for it (its absinfo).

A pad sends events only when something changes, so a held button is silent. The reader thread
wakes every POLL_S whether or not an event came, and each wake-up re-states the pad's intent: the
switch stays held only while the thread runs and the device answers. Unplugged, or its thread
dead, the pad falls silent and the dead man's switch lets go within the input timeout.
"""

import json
import logging
import math
import select
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from profiles.schema import Teleop
from runtime.teleop.operator import Intent, OperatorPanel

log = logging.getLogger("navrun")

POLL_S = 0.01
SOURCE = "gamepad"
TRIGGERS = ("ABS_Z", "ABS_RZ", "ABS_GAS", "ABS_BRAKE")  # at rest at their minimum: read 0 to 1
REPLAY_SCHEME = "replay:"


@dataclass(frozen=True)
class PadLayout:
    """Which control does what; an axis name after "-" is read reversed."""

    steer_axis: str
    throttle_axis: str
    strafe_axis: str
    deadman_button: str
    arm_button: str
    stop_button: str


LAYOUTS = {
    # Steering on the left stick (pushed right turns right, so reversed for REP 103's left-positive),
    # throttle on the right trigger, strafing on the right stick, the dead man's switch under the
    # left index finger.
    "standard": PadLayout("-ABS_X", "ABS_RZ", "-ABS_RX", "BTN_TL", "BTN_START", "BTN_SELECT"),
    # A pad without analog triggers: throttle is the left stick pushed forward, steering the right.
    "sticks": PadLayout("-ABS_RX", "-ABS_Y", "", "BTN_TL", "BTN_START", "BTN_SELECT"),
}


def layout_for(teleop: Teleop) -> PadLayout:
    base = LAYOUTS[teleop.gamepad]
    overrides = {
        name: getattr(teleop, name)
        for name in ("steer_axis", "throttle_axis", "strafe_axis", "deadman_button", "arm_button", "stop_button")
        if getattr(teleop, name)
    }
    return PadLayout(**{**base.__dict__, **overrides})


@dataclass(frozen=True, slots=True)
class AxisRange:
    minimum: int
    maximum: int
    flat: int = 0  # the dead zone around the centre the device reports

    def scaled(self, value: int, trigger: bool) -> float:
        """-1 to 1 about the centre, the dead zone read as 0; a trigger 0 to 1 from its rest."""
        span = self.maximum - self.minimum
        if span <= 0:
            return 0.0
        if trigger:
            return (value - self.minimum) / span
        centre = (self.maximum + self.minimum) / 2
        offset = value - centre
        if abs(offset) <= self.flat:
            return 0.0
        return max(-1.0, min(1.0, offset / (span / 2)))


class PadSource(Protocol):
    """Where a pad's events come from: the device, or a recording of one."""

    name: str

    def ranges(self) -> dict[str, AxisRange]: ...

    def read(self, timeout_s: float) -> list[Any]:
        """The events that came within timeout_s (evdev InputEvents); raises OSError once gone."""
        ...

    def state(self) -> tuple[dict[int, int], list[int]] | None:
        """Every axis's value and the keys held, as the pad has them now; None if it cannot say."""
        ...

    def close(self) -> None: ...


class PadState:
    """The pad's controls as its events leave them, read out as an Intent at each SYN_REPORT.

    Pure: no device, no clock. SYN_DROPPED (the kernel's buffer overflowed, events were lost) lets
    go of the switch until the next whole report, and the reader asks the device for its state."""

    def __init__(self, layout: PadLayout, ranges: dict[str, AxisRange]) -> None:
        from evdev import ecodes

        self._ecodes = ecodes
        self.layout = layout
        self._axes: dict[int, tuple[str, bool, AxisRange]] = {}
        for role in ("steer_axis", "throttle_axis", "strafe_axis"):
            spec = getattr(layout, role)
            if not spec:
                continue
            name = spec.removeprefix("-")
            code = _code(ecodes, name, "EV_ABS", role)
            if name not in ranges:
                raise ValueError(f"teleop.{role} {name}: the pad has no such axis (it has {', '.join(sorted(ranges))})")
            self._axes[code] = (role, spec.startswith("-"), ranges[name])
        self._buttons = {
            _code(ecodes, getattr(layout, role), "EV_KEY", role): role
            for role in ("deadman_button", "arm_button", "stop_button")
        }
        self._values = {role: 0.0 for role in ("steer_axis", "throttle_axis", "strafe_axis")}
        self._pressed: set[str] = set()
        self.intent = Intent()
        self.dropped = False  # events were lost: the state waits for resync() or a whole report
        self.arm_presses = 0
        self.stop_presses = 0

    def feed(self, event: Any) -> None:
        e = self._ecodes
        if event.type == e.EV_ABS and event.code in self._axes:
            role, reversed_, axis = self._axes[event.code]
            trigger = e.ABS[event.code] in TRIGGERS
            value = axis.scaled(event.value, trigger)
            self._values[role] = -value if reversed_ else value
        elif event.type == e.EV_KEY and event.code in self._buttons:
            role = self._buttons[event.code]
            if event.value and role not in self._pressed:  # 1 pressed, 2 autorepeat, 0 released
                self.arm_presses += role == "arm_button"
                self.stop_presses += role == "stop_button"
            (self._pressed.add if event.value else self._pressed.discard)(role)
        elif event.type == e.EV_SYN and event.code == e.SYN_DROPPED:
            self.dropped = True
            self.intent = Intent()
        elif event.type == e.EV_SYN and event.code == e.SYN_REPORT:
            if self.dropped:
                self.dropped = False
                return  # the report that ends a drop is incomplete; the next whole one counts
            v = self._values
            held = "deadman_button" in self._pressed
            self.intent = Intent(v["steer_axis"], v["throttle_axis"], v["strafe_axis"], held)

    def resync(self, axis_values: dict[int, int], keys: list[int]) -> None:
        """After SYN_DROPPED: the device's state as it stands, read from it."""
        e = self._ecodes
        for code, value in axis_values.items():
            if code in self._axes:
                self.feed(_Event(e.EV_ABS, code, value))
        self._pressed = {self._buttons[code] for code in keys if code in self._buttons}
        self.dropped = False
        self.feed(_Event(e.EV_SYN, e.SYN_REPORT, 0))


@dataclass(frozen=True, slots=True)
class _Event:
    type: int
    code: int
    value: int


def _code(ecodes: Any, name: str, kind: str, role: str) -> int:
    code = ecodes.ecodes.get(name)
    prefix = {"EV_ABS": ("ABS_",), "EV_KEY": ("BTN_", "KEY_")}[kind]
    if code is None or not name.startswith(prefix):
        raise ValueError(f"teleop.{role} {name!r}: not an evdev {' or '.join(prefix)} code name")
    return int(code)


class DeviceSource:
    """A pad's /dev/input/eventN, read without blocking the thread longer than the timeout."""

    def __init__(self, path: str) -> None:
        from evdev import InputDevice

        try:
            self._device = InputDevice(path)
        except OSError as exc:
            raise ValueError(f"--gamepad {path}: {exc.strerror or exc}") from None
        self.name = self._device.name

    def ranges(self) -> dict[str, AxisRange]:
        from evdev import ecodes

        axes = self._device.capabilities().get(ecodes.EV_ABS, [])
        return {_abs_name(ecodes, code): AxisRange(info.min, info.max, info.flat) for code, info in axes}

    def read(self, timeout_s: float) -> list[Any]:
        ready, _, _ = select.select([self._device.fd], [], [], timeout_s)
        if not ready:
            return []
        return list(self._device.read())

    def state(self) -> tuple[dict[int, int], list[int]]:
        """Every axis's value and the keys held, as the device has them now."""
        from evdev import ecodes

        axes = self._device.capabilities().get(ecodes.EV_ABS, [])
        return {code: self._device.absinfo(code).value for code, _ in axes}, self._device.active_keys()

    def close(self) -> None:
        self._device.close()


def _abs_name(ecodes: Any, code: int) -> str:
    name = ecodes.ABS[code]
    return name if isinstance(name, str) else name[0]


class ReplaySource:
    """A pad's events from a file, at their times from the first read: to drive the same way again,
    and to test the gamepad path with evdev's own events. JSON lines: a header
    {"device": NAME, "abs": {AXIS: [MIN, MAX, FLAT], ...}}, then [SECONDS, TYPE, CODE, VALUE] per
    event, by name ([0.52, "EV_KEY", "BTN_TL", 1]). Past its end, the pad is gone."""

    def __init__(self, path: Path) -> None:
        from evdev import InputEvent, ecodes

        try:
            lines = path.read_text().splitlines()
            header = json.loads(lines[0])
            self.name = str(header["device"])
            self._ranges = {name: AxisRange(*values) for name, values in header["abs"].items()}
            rows = [json.loads(line) for line in lines[1:] if line.strip()]
            codes = ecodes.ecodes
            events = [
                (float(t), InputEvent(int(t), round(math.modf(t)[0] * 1e6), codes[kind], codes[code], int(v)))
                for t, kind, code, v in rows
            ]
        except (OSError, IndexError, KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"--gamepad {REPLAY_SCHEME}{path}: not a recorded pad ({exc})") from None
        self._events: Iterator[tuple[float, Any]] = iter(events)
        self._next = next(self._events, None)
        self._start: float | None = None

    def ranges(self) -> dict[str, AxisRange]:
        return self._ranges

    def read(self, timeout_s: float) -> list[Any]:
        now = time.monotonic()
        if self._start is None:
            self._start = now
        if self._next is None:
            raise OSError("the recording ended")
        due = self._start + self._next[0]
        if due > now:
            time.sleep(min(timeout_s, due - now))
        events = []
        elapsed = time.monotonic() - self._start
        while self._next is not None and self._next[0] <= elapsed:
            events.append(self._next[1])
            self._next = next(self._events, None)
        return events

    def state(self) -> None:
        return None  # a recording has only its events

    def close(self) -> None:
        self._next = None


def open_pad(spec: str) -> PadSource:
    """--gamepad: a device path, `auto` (the first device with a gamepad's buttons), or replay:FILE."""
    try:
        import evdev  # noqa: F401  (the one place that says it is missing)
    except ImportError:
        raise ValueError("--gamepad needs python-evdev: pip install 'navrun[gamepad]'") from None
    if spec.startswith(REPLAY_SCHEME):
        return ReplaySource(Path(spec.removeprefix(REPLAY_SCHEME)))
    if spec == "auto":
        return DeviceSource(_first_gamepad())
    return DeviceSource(spec)


def _first_gamepad() -> str:
    from evdev import InputDevice, ecodes, list_devices

    for path in list_devices():
        try:
            with InputDevice(path) as device:
                keys = device.capabilities().get(ecodes.EV_KEY, [])
        except OSError:
            continue
        if ecodes.BTN_GAMEPAD in keys:
            return path
    raise ValueError("--gamepad auto: no gamepad among /dev/input/event* (plugged in? navrun's user in group 'input'?)")


class Gamepad:
    """The pad's reader thread, writing the operator's intent to the panel."""

    def __init__(self, source: PadSource, layout: PadLayout, panel: OperatorPanel) -> None:
        self.source = source
        self.state = PadState(layout, source.ranges())
        self.panel = panel
        self.events = 0
        self.error = ""
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="gamepad", daemon=True)

    def start(self) -> "Gamepad":
        log.info("gamepad: %s", self.source.name)
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self.source.close()
        self.panel.release(SOURCE)

    def _run(self) -> None:
        arms = stops = 0
        while not self._stop.is_set():
            try:
                events = self.source.read(POLL_S)
            except OSError as exc:
                self.error = str(exc.strerror or exc)
                log.warning("gamepad %s: %s; its dead man's switch is let go", self.source.name, self.error)
                self.panel.release(SOURCE)
                return
            for event in events:
                self.state.feed(event)
            self.events += len(events)
            snapshot = self.state.dropped and self.source.state()
            if snapshot:
                self.state.resync(*snapshot)
            if self.state.stop_presses > stops:
                stops = self.state.stop_presses
                self.panel.request_stop()
            elif self.state.arm_presses > arms:
                arms = self.state.arm_presses
                self.panel.request_arm()
            self.panel.update(self.state.intent, SOURCE)

    def report(self) -> dict[str, Any]:
        return {"device": self.source.name, "events": self.events, "error": self.error}
