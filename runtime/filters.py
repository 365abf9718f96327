"""Temporal filters over the network's class decisions: update(x) -> x, reset()."""

from collections import deque


class MedianFilter:
    """Median of the last `window` class indices (000_f9af2950c2ee09f5.txt uses 3).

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
