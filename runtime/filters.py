"""Temporal filters over the network's class decisions: update(x) -> x, reset()."""

from collections import Counter, deque
from typing import Protocol

from profiles.schema import Filter


class ClassFilter(Protocol):
    def update(self, x: int) -> int: ...

    def reset(self) -> None: ...


class MedianFilter:
    """Median of the last `window` class indices ("Uncalibrated Spherical Images" uses 3).

    While it fills, and for an even count, it returns the lower median, so the output is always a
    class that was actually predicted.
    """

    def __init__(self, window: int) -> None:
        if window < 1 or window % 2 == 0:
            raise ValueError(f"median window must be odd and at least 1, got {window}")
        self._values: deque[int] = deque(maxlen=window)

    def update(self, x: int) -> int:
        self._values.append(x)
        ordered = sorted(self._values)
        return ordered[(len(ordered) - 1) // 2]

    def reset(self) -> None:
        self._values.clear()


class ModeFilter:
    """The most frequent of the last `window` class indices, for classes with no order, where a
    median means nothing (the goal profile's actions: the median of backward, strafe-left and
    rotate-CW would be strafe-right). A tie goes to the newest of the tied classes."""

    def __init__(self, window: int) -> None:
        if window < 1:
            raise ValueError(f"mode window must be at least 1, got {window}")
        self._values: deque[int] = deque(maxlen=window)

    def update(self, x: int) -> int:
        self._values.append(x)
        counts = Counter(self._values)
        top = max(counts.values())
        return next(v for v in reversed(self._values) if counts[v] == top)

    def reset(self) -> None:
        self._values.clear()


def filter_for(config: Filter) -> ClassFilter:
    return ModeFilter(config.window) if config.kind == "mode" else MedianFilter(config.window)
