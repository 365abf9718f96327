"""Optional realtime setup for the control thread, applied where permitted and reported either way.

The report says what is in effect, read back from the kernel, not what navrun asked for: a unit's
CPUAffinity= or a `taskset` around navrun pins the thread without the profile saying so.
"""

import gc
import os

from profiles.schema import Realtime


def apply_realtime(config: Realtime) -> dict[str, str]:
    """What is in effect after applying the profile's settings; never raises for a missing
    permission or platform. A setting that could not be applied says why beside what is in effect."""
    applied: dict[str, str] = {}
    fifo_asked = ""
    if config.sched_fifo_priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(config.sched_fifo_priority))
        except (PermissionError, OSError, AttributeError) as exc:
            fifo_asked = f" (priority {config.sched_fifo_priority} asked, skipped: {exc.__class__.__name__}: {exc})"
    applied["sched_fifo"] = scheduling_in_effect() + fifo_asked
    affinity_asked = " (inherited: the profile sets none)"
    if config.cpu_affinity:
        try:
            os.sched_setaffinity(0, set(config.cpu_affinity))
            affinity_asked = ""
        except (OSError, ValueError, AttributeError) as exc:
            asked = ",".join(map(str, config.cpu_affinity))
            affinity_asked = f" ({asked} asked, skipped: {exc.__class__.__name__}: {exc})"
    applied["cpu_affinity"] = affinity_in_effect() + affinity_asked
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


def scheduling_in_effect() -> str:
    """The calling thread's policy as the kernel has it: 'priority N' under SCHED_FIFO, else 'off'."""
    try:
        policy = os.sched_getscheduler(0)
        priority = os.sched_getparam(0).sched_priority
    except (OSError, AttributeError):  # a platform without the calls
        return "unknown"
    if policy == os.SCHED_FIFO:
        return f"priority {priority}"
    if policy == os.SCHED_RR:
        return f"round-robin priority {priority}"
    return "off"


def affinity_in_effect() -> str:
    """The CPUs the calling thread may run on, as the kernel has them, e.g. '1' or '0,1'."""
    try:
        return ",".join(map(str, sorted(os.sched_getaffinity(0))))
    except (OSError, AttributeError):
        return "unknown"
