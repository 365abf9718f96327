"""Gamepad event sequences in `--gamepad replay:` files: evdev's own event types and codes, with the
ranges the kernel's xpad driver reports for an Xbox 360 pad. Composed here, event by event, as the
pad would send them: no device is needed."""

import json
from pathlib import Path

XPAD_360 = {
    "ABS_X": [-32768, 32767, 128],
    "ABS_Y": [-32768, 32767, 128],
    "ABS_RX": [-32768, 32767, 128],
    "ABS_RY": [-32768, 32767, 128],
    "ABS_Z": [0, 255, 0],
    "ABS_RZ": [0, 255, 0],
}


class PadScript:
    """Events at times in seconds, each control change closed by its SYN_REPORT as the kernel does."""

    def __init__(self) -> None:
        self.rows: list[list[object]] = []

    def at(self, t: float, *changes: tuple[str, str, int]) -> "PadScript":
        self.rows += [[round(t, 4), kind, code, value] for kind, code, value in changes]
        self.rows.append([round(t, 4), "EV_SYN", "SYN_REPORT", 0])
        return self

    def press(self, t: float, button: str) -> "PadScript":
        return self.at(t, ("EV_KEY", button, 1)).at(t + 0.08, ("EV_KEY", button, 0))

    def write(self, path: Path, device: str = "Microsoft X-Box 360 pad") -> Path:
        lines = [json.dumps({"device": device, "abs": XPAD_360})] + [json.dumps(row) for row in self.rows]
        path.write_text("\n".join(lines) + "\n")
        return path


# The replay's clock starts with the pad's thread, before the loop's first tick and the arming
# handshake: the first hold comes this long after START, so that the robot is armed by then.
ARMED_BY_S = 2.0


def dead_man_trials(trials: int, start_s: float = 1.0, hold_s: float = 0.5, rest_s: float = 0.7) -> PadScript:
    """Arm with START, then trials times: hold the dead man's switch (BTN_TL) with the right trigger
    half in and the stick a little left, and let go of the switch with the trigger still in."""
    script = PadScript().press(start_s, "BTN_START")
    t = start_s + ARMED_BY_S
    for trial in range(trials):
        steer = 8000 if trial % 2 else -8000
        script.at(t, ("EV_KEY", "BTN_TL", 1), ("EV_ABS", "ABS_RZ", 128), ("EV_ABS", "ABS_X", steer))
        script.at(t + hold_s, ("EV_KEY", "BTN_TL", 0))
        script.at(t + hold_s + 0.05, ("EV_ABS", "ABS_RZ", 0), ("EV_ABS", "ABS_X", 0))
        t += hold_s + rest_s
    return script.at(t, ("EV_ABS", "ABS_Y", 0))  # the recording's end: the pad is gone
