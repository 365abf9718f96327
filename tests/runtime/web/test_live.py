"""Foxglove live: a client speaking the Foxglove SDK's WebSocket protocol (foxglove.sdk.v1) is told of
the recording's channels, subscribes, and receives the camera and the ticks as the robot drives."""

import base64
import json
import re
import struct
import subprocess
import time

import cv2
import numpy as np
from websockets.sync.client import connect

from tests.runtime.web.conftest import NAVRUN

LIVE_LINE = re.compile(r"Foxglove live: (ws://\S+)")
MESSAGE_DATA = 0x01  # the protocol's binary opcode for a message on a subscription


def start(tmp_path, *args: str) -> tuple[subprocess.Popen[str], str]:
    process = subprocess.Popen(
        [NAVRUN, *args, "--quiet", "--report", str(tmp_path / "run.json")], stderr=subprocess.PIPE, text=True
    )
    assert process.stderr is not None
    for line in process.stderr:
        match = LIVE_LINE.search(line)
        if match:
            return process, match.group(1)
    raise AssertionError("navrun printed no Foxglove address")


def test_foxglove_receives_the_camera_and_the_ticks_live(tmp_path):
    process, url = start(tmp_path, "--profile", "scooter", "--sim", "--live", "0", "--duration", "8")
    received: dict[str, list[dict]] = {"/camera": [], "/navrun/tick": []}
    try:
        with connect(url, subprotocols=["foxglove.sdk.v1"]) as client:
            assert client.subprotocol == "foxglove.sdk.v1"
            channels: dict[str, dict] = {}
            deadline = time.monotonic() + 10
            while len(channels) < 5 and time.monotonic() < deadline:
                message = json.loads(client.recv(timeout=5))
                if message["op"] == "advertise":
                    channels.update({c["topic"]: c for c in message["channels"]})
            assert channels["/camera"]["schemaName"] == "foxglove.CompressedImage"
            assert channels["/navrun/tick"]["encoding"] == "json"
            by_subscription = {1: "/camera", 2: "/navrun/tick"}
            subscriptions = [{"id": n, "channelId": channels[topic]["id"]} for n, topic in by_subscription.items()]
            client.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
            while time.monotonic() < deadline and min(len(v) for v in received.values()) < 5:
                data = client.recv(timeout=5)
                if isinstance(data, bytes) and data[0] == MESSAGE_DATA:
                    subscription, _ = struct.unpack_from("<IQ", data, 1)
                    received[by_subscription[subscription]].append(json.loads(data[13:]))
    finally:
        _, stderr = process.communicate(timeout=60)
    assert process.returncode == 0, stderr
    frame = received["/camera"][-1]
    image = cv2.imdecode(np.frombuffer(base64.b64decode(frame["data"]), np.uint8), cv2.IMREAD_UNCHANGED)
    assert frame["format"] == "png" and image.dtype == np.uint16  # the scooter's depth, as recorded
    ticks = [t["tick"] for t in received["/navrun/tick"]]
    assert len(ticks) >= 5 and ticks == sorted(ticks)
    report = json.loads((tmp_path / "run.json").read_text())
    assert report["live"]["published"]["ticks"] >= 5 and report["live"]["dropped_ticks"] == 0
