"""ONNX Runtime's own log lines, passed through navrun's logging.

ONNX Runtime's C++ logger writes straight to file descriptor 2, in ANSI colour, with its
severity as a letter in the line (`[W:onnxruntime:...]`). Under systemd those lines would reach
the journal at the stream's default priority, with escape codes that make journald store them
as binary, and `journalctl -p warning` would miss them. Here fd 2 is pointed at a file while
ONNX Runtime is imported and while a session is built (when it logs); afterwards each of its
lines is logged again at its own severity, without colour, and any other line is written back
to fd 2 as it was.
"""

import contextlib
import functools
import logging
import os
import re
import sys
import tempfile
from collections.abc import Iterator
from types import ModuleType

log = logging.getLogger("navrun.onnxruntime")
# e.g. "\x1b[0;93m2026-12-24 00:42:10.664 [W:onnxruntime:Default, cpuid_info.cc:116 LogEarlyWarning] text\x1b[m"
COLOUR = r"(?:\x1b\[[0-9;]*m)*"
ORT_LINE = re.compile(COLOUR + r"\d{4}-\d\d-\d\d [0-9:.]+ \[([VIWEF]):onnxruntime:[^\]]*\] (.*?)" + COLOUR)
LEVELS = {"V": logging.DEBUG, "I": logging.INFO, "W": logging.WARNING, "E": logging.ERROR, "F": logging.CRITICAL}
# SessionOptions.log_severity_level for the profile's model.log_level
SEVERITY = {"verbose": 0, "info": 1, "warning": 2, "error": 3, "fatal": 4}


@functools.cache
def onnxruntime() -> ModuleType:
    """The onnxruntime module, imported on first use with its import-time warnings routed."""
    with routed_native_log():
        import onnxruntime as ort
    return ort


@contextlib.contextmanager
def routed_native_log() -> Iterator[None]:
    """While inside, what native code writes to fd 2 is held back; on leaving, ONNX Runtime's
    lines are logged at their severity and the rest written back unchanged, in order."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        try:
            yield
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            held.seek(0)
            relog(held.read().decode(errors="replace"))


def relog(text: str) -> None:
    """Each of ONNX Runtime's lines logged at its severity; any other line written back to fd 2."""
    for line in text.splitlines():
        match = ORT_LINE.fullmatch(line)
        if match is None:
            os.write(2, f"{line}\n".encode())
        else:
            log.log(LEVELS[match[1]], "onnxruntime: %s", match[2])
