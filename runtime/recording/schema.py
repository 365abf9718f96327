"""The channels of a navrun recording, their JSON schemas, and its metadata names: one place that
the recorder writes by and `navrun replay` reads by (docs/record.md).

Frames and log lines use Foxglove's well-known schemas, which its Image and Log panels show; the
schema names must be exactly Foxglove's.
"""

from dataclasses import dataclass
from typing import Any

FRAME_CODECS = ("png", "jpeg")  # for colour; depth is PNG, and other frames are raw
META_RUN = "navrun"  # the profile and how frames were encoded
META_MODEL = "navrun.model."  # one per model of the pipeline: path, sha256 and contract
GOAL_ATTACHMENT = "goal_image.png"  # the target view a goal model steered towards

_TIME = {
    "type": "object",
    "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer", "minimum": 0}},
}
_COMMAND = {
    "type": ["object", "null"],
    "properties": {
        "steer_deg": {"type": "number"},
        "speed_mps": {"type": "number"},
        "ttl_ms": {"type": "integer"},
        "lateral_mps": {"type": "number"},
    },
}


@dataclass(frozen=True)
class Channel:
    topic: str
    schema: str
    json_schema: dict[str, Any]


def _object(properties: dict[str, Any]) -> dict[str, Any]:
    return {"type": "object", "properties": properties}


CHANNELS = {
    "camera": Channel(
        "/camera",
        "foxglove.CompressedImage",
        _object(
            {
                "timestamp": _TIME,
                "frame_id": {"type": "string"},
                "data": {"type": "string", "contentEncoding": "base64"},
                "format": {"type": "string"},
            }
        ),
    ),
    # Frames that are no image (an event camera's voxel grids, float32 depth), exact and raw.
    "raw_frame": Channel(
        "/camera/raw",
        "navrun.RawFrame",
        _object(
            {
                "timestamp": _TIME,
                "shape": {"type": "array", "items": {"type": "integer"}},
                "dtype": {"type": "string", "description": "numpy's name, little-endian: float32"},
                "data": {"type": "string", "contentEncoding": "base64"},
            }
        ),
    ),
    "tick": Channel(
        "/navrun/tick",
        "navrun.Tick",
        _object(
            {
                "tick": {"type": "integer", "description": "the tick's number, from 0"},
                "state": {"type": "string", "description": "the supervisor's state after the tick"},
                "action": {"type": "string", "description": "what the supervisor did: DRIVE, HOLD, ARM, SAFE_STOP"},
                "frame_seq": {"type": ["integer", "null"], "description": "the frame inferred; null: none"},
                "t_capture_ns": {"type": ["integer", "null"], "description": "its capture time, loop clock"},
                "logits": {"type": ["array", "null"], "items": {"type": "number"}},
                "class": {"type": ["integer", "null"], "description": "the model's class; null if not finite"},
                "filtered": {"type": ["integer", "null"], "description": "the class in hand after the tick"},
                "command": {**_COMMAND, "description": "what the loop asked for; null: a safe stop"},
                "sent": {**_COMMAND, "description": "what went on the wire, quantised; null: nothing"},
                "stages_us": {"type": "object", "additionalProperties": {"type": "integer"}},
            }
        ),
    ),
    "telemetry": Channel(
        "/navrun/telemetry",
        "navrun.Telemetry",
        {"type": "object", "description": "the controller's newest TELEMETRY (docs/protocol.md)"},
    ),
    "log": Channel(
        "/navrun/log",
        "foxglove.Log",
        _object(
            {
                "timestamp": _TIME,
                "level": {"type": "integer", "description": "1 debug, 2 info, 3 warning, 4 error, 5 fatal"},
                "message": {"type": "string"},
                "name": {"type": "string"},
                "file": {"type": "string"},
                "line": {"type": "integer"},
            }
        ),
    ),
}
