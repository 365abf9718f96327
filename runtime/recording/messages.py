"""The messages of a recording's channels, built from the loop after a tick: one definition that
the recorder writes to FILE.mcap and Foxglove live (runtime/web/live.py) publishes, so Foxglove
shows a running robot as it shows a recording (the channels: schema.py, docs/record.md)."""

import base64
import logging
from dataclasses import asdict, dataclass
from typing import Any

import cv2
import numpy as np

from runtime.loop import ControlLoop

JPEG_QUALITY = 90

# foxglove.Log's levels: 1 debug, 2 info, 3 warning, 4 error, 5 fatal.
_LOG_LEVEL = {logging.DEBUG: 1, logging.INFO: 2, logging.WARNING: 3, logging.ERROR: 4, logging.CRITICAL: 5}


COUNTED_AS = {"camera": "frames", "raw_frame": "frames", "tick": "ticks", "telemetry": "telemetry"}


@dataclass(frozen=True)
class TickRecord:
    """What the control thread hands over: references and numbers, nothing encoded."""

    log_ns: int
    fields: dict[str, Any]
    pixels: np.ndarray | None
    t_capture_ns: int
    telemetry: dict[str, Any] | None


def tick_messages(record: TickRecord, codec: str) -> list[tuple[str, int, dict[str, Any]]]:
    """A tick's messages as (channel, log time, message), in the order they are written: its frame
    (codec png, jpeg, or raw for a frame that is no image), the tick, its new telemetry."""
    messages = []
    if record.pixels is not None:
        if codec == "raw":
            messages.append(("raw_frame", record.t_capture_ns, raw_message(record.pixels, record.t_capture_ns)))
        else:
            messages.append(("camera", record.t_capture_ns, image_message(record.pixels, record.t_capture_ns, codec)))
    messages.append(("tick", record.log_ns, record.fields))
    if record.telemetry is not None:
        messages.append(("telemetry", record.log_ns, record.telemetry))
    return messages


def tick_fields(loop: ControlLoop) -> dict[str, Any]:
    """/navrun/tick: what the tick saw, decided and sent (numbers and references only: cheap enough
    for the control thread)."""
    frame, inference, command = loop.last_frame, loop.last_inference, loop.last_command
    return {
        "tick": loop.counters.ticks - 1,  # this tick's number, from 0
        "state": loop.supervisor.state.value,
        "action": loop.last_action.value,
        "frame_seq": None if frame is None else frame.seq,
        "t_capture_ns": None if frame is None else frame.t_capture_ns,
        "logits": None if inference is None else inference.logits[0].tolist(),
        "class": None if inference is None or not inference.decision.finite else inference.decision.class_index,
        "filtered": loop.decider.filtered,
        "command": None if loop.last_asked is None else asdict(loop.last_asked),
        "sent": None if command is None else asdict(command),
        "stages_us": {k: v // 1000 for k, v in loop.last_tick.items() if v >= 0},
    }


def stamp(t_ns: int) -> dict[str, int]:
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


def image_message(pixels: np.ndarray, t_ns: int, codec: str) -> dict[str, Any]:
    """/camera, a foxglove.CompressedImage: PNG (lossless) or JPEG."""
    if codec == "jpeg":
        ok, data = cv2.imencode(".jpg", pixels, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    else:
        ok, data = cv2.imencode(".png", pixels, [cv2.IMWRITE_PNG_COMPRESSION, 1])  # lossless, and fast
    if not ok:
        raise OSError(f"OpenCV could not encode a {pixels.dtype} {pixels.shape} frame as {codec}")
    return {
        "timestamp": stamp(t_ns),
        "frame_id": "camera",
        "data": base64.b64encode(data.tobytes()).decode("ascii"),
        "format": codec,
    }


def raw_message(pixels: np.ndarray, t_ns: int) -> dict[str, Any]:
    """/camera/raw: a frame that is no image, exact."""
    little = pixels.astype(pixels.dtype.newbyteorder("<"), copy=False)
    return {
        "timestamp": stamp(t_ns),
        "shape": list(pixels.shape),
        "dtype": little.dtype.name,
        "data": base64.b64encode(np.ascontiguousarray(little).tobytes()).decode("ascii"),
    }


def log_message(log_ns: int, level: int, message: str, file: str, line: int) -> dict[str, Any]:
    """/navrun/log, a foxglove.Log."""
    return {
        "timestamp": stamp(log_ns),
        "level": _LOG_LEVEL.get(level, 0),
        "message": message,
        "name": "navrun",
        "file": file,
        "line": line,
    }
