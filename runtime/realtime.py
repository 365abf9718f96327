"""Optional realtime setup for the control thread, applied where permitted and reported either way."""

import gc
import os

from profiles.schema import Realtime


def apply_realtime(config: Realtime) -> dict[str, str]:
    """What was applied, or why not; never raises for a missing permission or platform."""
    applied: dict[str, str] = {}
    if config.sched_fifo_priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(config.sched_fifo_priority))
            applied["sched_fifo"] = f"priority {config.sched_fifo_priority}"
        except (PermissionError, OSError, AttributeError) as exc:
            applied["sched_fifo"] = f"skipped: {exc.__class__.__name__}: {exc}"
    else:
        applied["sched_fifo"] = "off"
    if config.cpu_affinity:
        try:
            os.sched_setaffinity(0, set(config.cpu_affinity))
            applied["cpu_affinity"] = ",".join(map(str, sorted(os.sched_getaffinity(0))))
        except (OSError, ValueError, AttributeError) as exc:
            applied["cpu_affinity"] = f"skipped: {exc.__class__.__name__}: {exc}"
    else:
        applied["cpu_affinity"] = "off"
    if config.gc == "freeze":
        # Everything allocated at start-up is moved out of the collector's view, so a collection
        # in the loop only walks what the loop itself allocated.
        gc.collect()
        gc.freeze()
        applied["gc"] = "frozen after start-up"
    elif config.gc == "disable":
        gc.collect()
        gc.disable()
        applied["gc"] = "disabled"
    else:
        applied["gc"] = "default"
    return applied
