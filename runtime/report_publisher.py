"""A long run's report, while it runs: every minute, and on SIGUSR1, one summary line in the log
and, when a report file was asked for, that file rewritten (atomically, see write_report).

It works on its own thread, so the file's fsync never delays a tick. It reads the loop's records
while the loop writes them, so a summary may mix one tick's counters with the next tick's. A
periodic summary can afford that. The final report is built after the loop has ended.
"""

import logging
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from runtime.report import summary_line, write_report

log = logging.getLogger("navrun")
INTERVAL_S = 60.0


class ReportPublisher:
    def __init__(
        self, make_report: Callable[[], dict[str, Any]], path: Path | None, interval_s: float = INTERVAL_S
    ) -> None:
        self.make_report = make_report
        self.path = path
        self.interval_s = interval_s
        self.published = 0
        self._wake = threading.Event()
        self._closing = False
        self._thread = threading.Thread(target=self._run, name="navrun-report", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def request(self) -> None:
        """Publish now. Safe in a signal handler: it only sets an event."""
        self._wake.set()

    def close(self) -> None:
        self._closing = True
        self._wake.set()
        if self._thread.is_alive():
            self._thread.join()

    def _run(self) -> None:
        while True:
            self._wake.wait(self.interval_s)
            self._wake.clear()
            if self._closing:
                return
            try:
                self.publish()
            except Exception as exc:  # a full disk must not end the run, nor later summaries
                log.error("could not publish the report: %s: %s", type(exc).__name__, exc)

    def publish(self) -> None:
        report = self.make_report()
        log.info("so far, %s", summary_line(report))  # "so far": not the final line, which has none
        if self.path is not None:
            write_report(report, self.path)
        self.published += 1
