"""The event array navrun reads from an event camera: one record per event, in time order.

The layout (docs/events.md) is what an event camera's SDK fills, one buffer at a time, and what an
event file (`.npy`) holds:

| field | dtype | meaning |
|---|---|---|
| `t` | int64 | nanoseconds on the sensor's clock, never decreasing |
| `x` | uint16 | column, 0 at the left, below the sensor width |
| `y` | uint16 | row, 0 at the top, below the sensor height |
| `p` | int8 | polarity: +1 brighter, -1 darker |

The simulated event camera writes this layout, and the capture side bins it into voxel grids.
"""

from pathlib import Path

import numpy as np

EVENT_DTYPE = np.dtype([("t", "<i8"), ("x", "<u2"), ("y", "<u2"), ("p", "i1")])


class EventFormatError(ValueError):
    pass


def event_array_error(events: np.ndarray, width: int, height: int) -> str:
    """'' if events fit the layout and a width x height sensor, else one line on the first problem."""
    if events.dtype != EVENT_DTYPE:
        return f"events have dtype {events.dtype}, not the event layout {EVENT_DTYPE.descr} (docs/events.md)"
    if events.ndim != 1:
        return f"events must be a 1-D array of records, not {events.ndim}-D"
    if not len(events):
        return ""
    if np.any(np.diff(events["t"]) < 0):
        first = int(np.argmax(np.diff(events["t"]) < 0)) + 1
        return f"event {first} is earlier than the one before it: events must be in time order"
    x, y = int(events["x"].max()), int(events["y"].max())
    if x >= width or y >= height:
        return f"an event lies outside the {width}x{height} sensor (x up to {x}, y up to {y})"
    if not np.all(np.abs(events["p"]) == 1):
        return "an event has a polarity other than +1 or -1"
    return ""


def read_event_file(path: Path, width: int, height: int) -> np.ndarray:
    """An event file's array, checked; EventFormatError with one line if it is not one."""
    try:
        events = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise EventFormatError(f"{path}: not a readable .npy event array ({exc})") from None
    problem = event_array_error(events, width, height)
    if problem:
        raise EventFormatError(f"{path}: {problem}")
    return events


def write_event_file(path: Path, events: np.ndarray) -> None:
    if events.dtype != EVENT_DTYPE:
        raise EventFormatError(f"events have dtype {events.dtype}, not the event layout")
    np.save(path, events, allow_pickle=False)
