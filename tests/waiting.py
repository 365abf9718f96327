"""Waiting in a test for something a process does, judged by the thing itself, not by a sleep."""

import time
from collections.abc import Callable


def wait_until(condition: Callable[[], bool], timeout: float = 20.0, poll_s: float = 0.05) -> bool:
    """Whether condition held within timeout seconds, tried every poll_s."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(poll_s)
    return False
