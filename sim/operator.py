"""A scripted operator for `navrun teleop --sim-operator`: the world's expert at the controls,
driving through navrun's page as a person at a browser would.

It connects to the page's WebSocket, presses arm, and every SEND_S holds the dead man's switch with
the throttle full and the stick where the expert would steer from the robot's true pose as it was
REACTION_S ago (a person reacts late), plus a slow random wander (an Ornstein-Uhlenbeck drift of
WANDER_SHARE of full lock): the drives show the robot off the centreline and coming back, as a
person's do. Its commands go through the
same WebSocket, panel, dead man's switch, supervisor and link as a person's. Used by the tests and
to make training drives (docs/own-robot.md); nothing on a robot runs it.
"""

import json
import logging
import math
import random
import threading
import time
from collections import deque
from typing import Any

from profiles import Profile
from sim.expert import Expert
from sim.scene import Scene

log = logging.getLogger("navrun.world")
SEND_S = 0.02  # as the page does
CONNECT_TIMEOUT_S = 30.0
WANDER_SHARE = 0.05  # the drift's spread, as a share of full lock
WANDER_TIME_S = 1.5  # how long the drift takes to forget itself
REACTION_S = 0.2


class ScriptedOperator:
    def __init__(self, profile: Profile, scene: Scene, body: Any, url: str, seed: int) -> None:
        """body: the robot's pose as the world has it (x, y, yaw_rad), read from this thread."""
        self.expert = Expert(profile, scene)
        self.hardest_deg = max(abs(v) for v in profile.steering.classes_deg)
        self.body = body
        self.url = url
        self._random = random.Random(seed)
        self._wander = 0.0
        self._seen: deque[tuple[float, float, float]] = deque(maxlen=max(1, round(REACTION_S / SEND_S)))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="operator", daemon=True)
        self.sent = 0

    def start(self) -> "ScriptedOperator":
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)

    def _run(self) -> None:
        from websockets.exceptions import ConnectionClosed, InvalidHandshake
        from websockets.sync.client import connect

        deadline = time.monotonic() + CONNECT_TIMEOUT_S
        while not self._stop.is_set():
            try:
                with connect(self.url) as page:
                    page.send(json.dumps({"type": "arm"}))
                    self._drive(page)
                return
            except (OSError, InvalidHandshake) as exc:
                if time.monotonic() > deadline:
                    log.error("the scripted operator found no page at %s: %s", self.url, exc)
                    return
                time.sleep(0.2)
            except ConnectionClosed:
                return  # navrun is ending

    def _drive(self, page: Any) -> None:
        decay = math.exp(-SEND_S / WANDER_TIME_S)
        while not self._stop.wait(SEND_S):
            _drain(page)  # the page's frames and status: a person would look; this operator needs none
            self._wander = decay * self._wander + math.sqrt(1 - decay**2) * self._random.gauss(0, WANDER_SHARE)
            self._seen.append((self.body.x, self.body.y, self.body.yaw_rad))
            target = self.expert.steering_deg(*self._seen[0]) / self.hardest_deg  # the pose REACTION_S ago
            steer = max(-1.0, min(1.0, target + self._wander))
            page.send(json.dumps({"type": "hand", "steer": steer, "throttle": 1.0, "held": True}))
            self.sent += 1


def _drain(page: Any) -> None:
    while True:
        try:
            page.recv(timeout=0)
        except TimeoutError:
            return
