"""The page navrun serves on the robot: its static files and one WebSocket per browser, on threads of
their own (websockets' threading server), never the control thread.

- A snapshot from the loop (feed.py) is encoded once, by the encoder thread, and offered to every
  browser; each browser's sender thread sends the newest it has been offered, so a slow browser
  misses frames (counted) and holds up nobody.
- It binds to localhost unless told otherwise. On any other address every request needs the token,
  as `?token=` or the cookie the page is served with; without it: 401, and nothing moves.
- Driven by hand, a browser's drive messages go to the operator's panel as the input
  `web:N`; only one input holds the dead man's switch at a time. Its closing lets go of it at once.
  When the network drives, the page watches and may stop the run, nothing else.
"""

import hmac
import http
import json
import logging
import secrets
import threading
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from typing import Any, Protocol
from urllib.parse import parse_qs, urlsplit

import numpy as np

from profiles import Profile
from runtime.loop import ControlLoop
from runtime.teleop.operator import Intent, OperatorPanel
from runtime.web import address
from runtime.web.feed import PageFeed, Snapshot
from runtime.web.view import jpeg, viewable

log = logging.getLogger("navrun")
# websockets' own lines (each connection opened and closed) only when they are warnings.
_WEBSOCKETS_LOG = logging.getLogger("navrun.web.websockets")
_WEBSOCKETS_LOG.setLevel(logging.WARNING)

TOKEN_ENV = "NAVRUN_WEB_TOKEN"
COOKIE = "navrun_token"
STATIC = {
    "/": ("index.html", "text/html"),
    "/app.js": ("app.js", "text/javascript"),
    "/style.css": ("style.css", "text/css"),
}
TAKE_TIMEOUT_S = 0.2
MAX_MESSAGE_BYTES = 4096  # what a browser sends is a few numbers


def parse_address(spec: str) -> tuple[str, int]:
    """--web [HOST:]PORT; ValueError in one line for a malformed one, and where the web extra is not
    installed."""
    try:
        import websockets.sync.server  # noqa: F401  (checked here, before anything starts)
    except ImportError:
        raise ValueError("--web needs websockets: pip install 'navrun[web]'") from None
    return address.parse_address(spec, "--web")


def token_for(profile: Profile, host: str, environ: dict[str, str]) -> str:
    """The token a client must show: none on localhost; else web.token, $NAVRUN_WEB_TOKEN, or a new one."""
    if address.is_loopback(host):
        return ""
    return profile.web.token or environ.get(TOKEN_ENV, "") or secrets.token_urlsafe(16)


class _Browser:
    """One connected page: the newest frame and status offered to it, and its own sender thread."""

    def __init__(self, number: int, connection: Any) -> None:
        self.source = f"web:{number}"
        self.connection = connection
        self._condition = threading.Condition()
        self._frame: tuple[bytes | None, str] | None = None
        self._notes: list[str] = []  # replies to it (a refusal): sent before the next frame
        self._closed = False
        self.sent = 0
        self.dropped = 0

    def offer(self, frame: bytes | None, status: str) -> None:
        with self._condition:
            self.dropped += self._frame is not None
            self._frame = (frame, status)
            self._condition.notify()

    def note(self, text: str) -> None:
        with self._condition:
            self._notes.append(text)
            self._condition.notify()

    def close(self) -> None:
        with self._condition:
            self._closed = True
            self._condition.notify()

    def send_loop(self) -> None:
        from websockets.exceptions import ConnectionClosed

        while True:
            with self._condition:
                while self._frame is None and not self._notes and not self._closed:
                    self._condition.wait()
                if self._closed:
                    return
                frame, self._frame = self._frame, None
                notes, self._notes = self._notes, []
            try:
                for text in notes:
                    self.connection.send(text)
                if frame is not None:
                    image, status = frame
                    self.connection.send(status)
                    if image is not None:
                        self.connection.send(image)
                    self.sent += 1
            except ConnectionClosed:
                return


class RecordSwitch(Protocol):
    """--record's recorder, which the page may pause and resume (runtime/recording/writer.py)."""

    paused: bool


@dataclass
class PageControls:
    """What the page may do: drive by hand (the panel, teleop only), record, and stop. The page
    starts before the loop is built, which attach() then gives it."""

    panel: OperatorPanel | None
    stop_run: Callable[[], None] | None = None  # the network drives: the page's stop ends the run, as Ctrl-C does
    recorder: RecordSwitch | None = None  # teleop with --record: the page starts and stops it


class WebPage:
    """The page's server, its encoder, and the feed from the loop; a TickObserver (runtime/drive.py)."""

    def __init__(
        self, profile: Profile, address: tuple[str, int], token: str, controls: PageControls, records: bool = False
    ) -> None:
        """records: the run has --record, which the page may switch (driven by hand) once attached."""
        self.profile = profile
        self.host, self._port = address
        self.token = token
        self.controls = controls
        self.feed = PageFeed(profile.web.page_fps, controls.panel)
        self._frame_format = profile.camera.frame_format
        self._browsers: dict[int, _Browser] = {}
        self._lock = threading.Lock()
        self._numbers = 0
        self._stopping = threading.Event()
        self._server: Any = None
        self._threads: list[threading.Thread] = []
        self.refused_requests = 0
        self.connections = 0
        self.frames_encoded = 0
        self._gone = {"sent": 0, "dropped": 0}  # the counts of browsers that have left
        self._hello = {
            "type": "hello",
            "profile": profile.name,
            "mode": "teleop" if controls.panel is not None else "watch",
            "classes_deg": list(profile.steering.classes_deg),
            "rate_hz": profile.rate_hz,
            "recording_possible": controls.panel is not None and records,
        }

    @property
    def port(self) -> int:
        return self._port

    @property
    def operator_url(self) -> str:
        """Where a scripted operator on this machine reaches the page's WebSocket."""
        query = f"?token={self.token}" if self.token else ""
        host = "127.0.0.1" if self.host in ("0.0.0.0", "::") else self.host
        host = f"[{host}]" if ":" in host else host
        return f"ws://{host}:{self._port}/ws{query}"

    def attach(self, stop_run: Callable[[], None], recorder: RecordSwitch | None) -> None:
        """The run's stop, and, driven by hand, the recorder the page switches."""
        self.controls.stop_run = stop_run
        self.controls.recorder = recorder if self.controls.panel is not None else None

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        query = f"?token={self.token}" if self.token else ""
        return f"http://{host}:{self._port}/{query}"

    def start(self) -> "WebPage":
        from websockets.sync.server import serve

        try:
            self._server = serve(
                self._handle,
                self.host,
                self._port,
                process_request=self._process_request,
                max_size=MAX_MESSAGE_BYTES,
                compression=None,  # JPEG does not compress; deflating it costs the robot's CPU
                logger=_WEBSOCKETS_LOG,
            )
        except OSError as exc:
            raise ValueError(f"--web {self.host}:{self._port}: {exc.strerror or exc}") from None
        self._port = self._server.socket.getsockname()[1]
        for target, name in ((self._server.serve_forever, "web"), (self._encode_loop, "web-encode")):
            thread = threading.Thread(target=target, name=name, daemon=True)
            thread.start()
            self._threads.append(thread)
        where = "" if self.token else " (this machine only: --web 0.0.0.0:PORT serves others, with a token)"
        log.info("web page: %s%s", self.url, where)
        return self

    def close(self) -> None:
        self._stopping.set()
        if self._server is not None:
            self._server.shutdown()
        with self._lock:
            browsers = list(self._browsers.values())
        for browser in browsers:
            browser.close()
        for thread in self._threads:
            thread.join(timeout=2.0)

    # -- TickObserver --------------------------------------------------------------------------------
    def after_tick(self, loop: ControlLoop) -> None:
        self.feed.after_tick(loop)

    def report(self, loop: ControlLoop) -> dict[str, Any]:
        with self._lock:
            browsers = list(self._browsers.values())
        return {
            "web": {
                "url": self.url.split("?")[0],
                "connections": self.connections,
                "refused_requests": self.refused_requests,
                "frames_encoded": self.frames_encoded,
                "frames_sent": self._gone["sent"] + sum(b.sent for b in browsers),
                "frames_dropped_for_slow_browsers": self._gone["dropped"] + sum(b.dropped for b in browsers),
                **self.feed.report(loop),
            }
        }

    # -- HTTP --------------------------------------------------------------------------------------
    def _authorised(self, request: Any) -> bool:
        if not self.token:
            return True
        query = parse_qs(urlsplit(request.path).query).get("token", [""])[0]
        cookies = dict(
            part.strip().split("=", 1) for part in request.headers.get("Cookie", "").split(";") if "=" in part
        )
        shown = query or cookies.get(COOKIE, "")
        return hmac.compare_digest(shown.encode(), self.token.encode())

    def _process_request(self, connection: Any, request: Any) -> Any:
        from websockets.datastructures import Headers
        from websockets.http11 import Response

        if not self._authorised(request):
            self.refused_requests += 1
            return connection.respond(http.HTTPStatus.UNAUTHORIZED, "navrun: this page needs its token (?token=)\n")
        path = urlsplit(request.path).path
        if path == "/ws":
            if not _same_origin(request.headers):
                self.refused_requests += 1
                return connection.respond(http.HTTPStatus.FORBIDDEN, "navrun: a page from elsewhere may not drive\n")
            return None  # the WebSocket handshake goes on
        if path not in STATIC:
            return connection.respond(http.HTTPStatus.NOT_FOUND, "not found\n")
        name, kind = STATIC[path]
        body = resources.files("runtime.web").joinpath("static", name).read_bytes()
        headers = Headers([("Content-Type", f"{kind}; charset=utf-8"), ("Cache-Control", "no-store")])
        if self.token:
            headers["Set-Cookie"] = f"{COOKIE}={self.token}; HttpOnly; SameSite=Strict; Path=/"
        return Response(http.HTTPStatus.OK, "OK", headers, body)

    # -- WebSocket ---------------------------------------------------------------------------------
    def _handle(self, connection: Any) -> None:
        from websockets.exceptions import ConnectionClosed

        with self._lock:
            self._numbers += 1
            browser = _Browser(self._numbers, connection)
            self._browsers[self._numbers] = browser
            self.connections += 1
            self.feed.watchers = len(self._browsers)
        sender = threading.Thread(target=browser.send_loop, name=f"web-send-{self._numbers}", daemon=True)
        try:
            connection.send(json.dumps({**self._hello, "you": browser.source}))
            sender.start()
            for message in connection:
                self._on_message(browser, message)
        except ConnectionClosed:
            pass
        finally:
            if self.controls.panel is not None:
                self.controls.panel.release(browser.source)  # a page gone lets go at once
            browser.close()
            with self._lock:
                self._browsers = {n: b for n, b in self._browsers.items() if b is not browser}
                self._gone["sent"] += browser.sent
                self._gone["dropped"] += browser.dropped
                self.feed.watchers = len(self._browsers)

    def _on_message(self, browser: _Browser, message: str | bytes) -> None:
        try:
            data = json.loads(message)
            kind = data["type"]
        except (ValueError, TypeError, KeyError):
            return  # not the page's: ignored, and nothing moves
        panel = self.controls.panel
        if kind == "stop":
            log.warning("the page at %s asked for a stop", browser.source)
            if panel is None:
                if self.controls.stop_run is not None:
                    self.controls.stop_run()
            else:
                panel.request_stop()
        elif panel is None:
            browser.note(json.dumps({"type": "refused", "why": "the network drives: this page only watches and stops"}))
        elif kind == "arm":
            panel.request_arm()
        elif kind == "record" and self.controls.recorder is not None:
            self.controls.recorder.paused = data.get("on") is not True
            log.info("recording %s from the page", "paused" if self.controls.recorder.paused else "resumed")
        elif kind == "hand":
            intent = _intent(data)
            if not panel.update(intent, browser.source) and intent.held:
                browser.note(json.dumps({"type": "refused", "why": "another operator holds the dead man's switch"}))

    # -- the encoder -------------------------------------------------------------------------------
    def _encode_loop(self) -> None:
        while not self._stopping.is_set():
            snapshot = self.feed.mailbox.take(TAKE_TIMEOUT_S)
            if snapshot is None:
                continue
            image = None if snapshot.pixels is None else jpeg(viewable(snapshot.pixels, self._frame_format))
            recorder = self.controls.recorder
            status = json.dumps({**_status(snapshot), "recording": None if recorder is None else not recorder.paused})
            self.frames_encoded += 1
            with self._lock:
                browsers = list(self._browsers.values())
            for browser in browsers:
                browser.offer(image, status)


def _same_origin(headers: Any) -> bool:
    """A browser says which page opens a WebSocket (Origin): only navrun's own may, so that another
    site open in the operator's browser cannot reach the robot through it. A client that is no
    browser sends no Origin."""
    origin = headers.get("Origin")
    return origin is None or urlsplit(origin).netloc == headers.get("Host", "")


def _intent(data: dict[str, Any]) -> Intent:
    """A drive message as an Intent; anything malformed lets go of the switch."""
    try:
        return Intent(
            float(data.get("steer", 0.0)),
            float(data.get("throttle", 0.0)),
            float(data.get("strafe", 0.0)),
            data.get("held") is True,
        )
    except (TypeError, ValueError):
        return Intent()


def _status(s: Snapshot) -> dict[str, Any]:
    scores = None
    if s.logits is not None and np.all(np.isfinite(s.logits)):
        shifted = np.exp(s.logits - np.max(s.logits))
        scores = [round(float(v), 3) for v in shifted / shifted.sum()]
    return {
        "type": "status",
        "t_ms": s.t_ns // 1_000_000,
        "tick": s.tick,
        "state": s.state,
        "action": s.action,
        "deadline_misses": s.deadline_misses,
        "safe_stops": s.safe_stops,
        "link_healthy": s.link_healthy,
        "scores": scores,
        "model_class": s.model_class,
        "steer_deg": None if s.steer_deg is None else round(s.steer_deg, 2),
        "speed_mps": None if s.speed_mps is None else round(s.speed_mps, 3),
        "measured_speed_mps": None if s.measured_speed_mps is None else round(s.measured_speed_mps, 3),
        "holder": s.holder,
        "armed_wanted": s.armed_wanted,
    }
