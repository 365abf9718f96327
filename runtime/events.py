"""Safety and fault events, logged one line each as they happen.

A service that runs for weeks never reaches its final report, so supervisor transitions, link
losses and reconnects, and camera faults and reopens go to the log too. The control thread calls
observe() after each tick: between ticks, never inside one, and only counters are compared
unless something happened.
"""

import logging

from runtime.loop import ControlLoop
from runtime.supervisor import State

log = logging.getLogger("navrun")

LEVEL = {
    State.ARMED: logging.INFO,
    State.STARTING: logging.INFO,  # arming, or re-arming after a healthy run
    State.DEGRADED: logging.WARNING,
    State.FAILSAFE: logging.WARNING,
    State.STOPPED: logging.ERROR,
}
WHAT = {
    State.ARMED: "armed, driving",
    State.STARTING: "re-arming the controller",
    State.DEGRADED: "safe stop",
    State.FAILSAFE: "failsafe, holding",
    State.STOPPED: "stopped for good, holding",
}


class EventLog:
    def __init__(self, loop: ControlLoop) -> None:
        self.loop = loop
        self._transitions = 0
        self._disconnects = 0
        self._reconnects = 0
        self._reopens = 0
        self._camera_error: str | None = None
        self._frame_fault = ""
        self._late_cause = ""

    def observe(self) -> None:
        loop = self.loop
        supervisor, stats, camera = loop.supervisor, loop.link.stats, loop.camera
        if supervisor.transition_count != self._transitions:
            new = min(supervisor.transition_count - self._transitions, len(supervisor.transitions))
            self._transitions = supervisor.transition_count
            for state, why in list(supervisor.transitions)[-new:]:
                self._transition(state, why, supervisor.finished)
        if stats.disconnects != self._disconnects:
            self._disconnects = stats.disconnects
            log.warning("the link to %s was lost (%d so far); reconnecting", loop.link.config.url, stats.disconnects)
        if stats.reconnects != self._reconnects:
            self._reconnects = stats.reconnects
            log.info("the link to %s reconnected (%d so far)", loop.link.config.url, stats.reconnects)
        if camera.error != self._camera_error:
            self._camera_error = camera.error
            if camera.error:
                log.error("camera fault: %s", camera.error)
        if loop.frame_fault != self._frame_fault:  # a new kind of bad frame: the counters count the rest
            self._frame_fault = loop.frame_fault
            log.error("camera fault: %s; such frames are never acted on", loop.frame_fault)
        if camera.reopens != self._reopens:
            self._reopens = camera.reopens
            log.warning("camera reopened (%d so far)", camera.reopens)

    def check_late_commands(self) -> None:
        """Once a second: whether the controller refuses commands as late, and why, when that changes."""
        late = self.loop.link.late_cause()
        if late and late != self._late_cause:
            log.warning("the controller refuses commands as late: %s", late)
        self._late_cause = late

    @staticmethod
    def _transition(state: State, why: str, finished: bool) -> None:
        if state is State.STOPPED and finished:  # the run is over: a shutdown, or the end of a recording
            log.info("stopped: %s", why)
            return
        log.log(LEVEL[state], "%s: %s", WHAT[state], why)
