"""The page's WebSocket as a browser speaks it, from a plain client: one operator at a time, a page
gone lets go at once, and a page that only watches when the network drives."""

import json
import subprocess
import threading
import time

import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from tests.runtime.web.conftest import NAVRUN, serve


def ws_url(base: str) -> str:
    return base.replace("http://", "ws://") + "ws"


def hand(held: bool, throttle: float = 1.0) -> str:
    return json.dumps({"type": "hand", "steer": 0.0, "throttle": throttle, "held": held})


def statuses_until(connection, condition, timeout: float = 10.0) -> dict:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            message = connection.recv(timeout=0.05)
        except TimeoutError:
            continue
        if isinstance(message, str):
            status = json.loads(message)
            if condition(status):
                return status
    raise AssertionError("the condition never held")


def refused_while_trying(page, timeout: float = 5.0) -> dict:
    """A second page asks for the switch until it is told no, as a person would press again."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        page.send(hand(True))
        try:
            message = page.recv(timeout=0.1)
        except TimeoutError:
            continue
        if isinstance(message, str) and json.loads(message).get("type") == "refused":
            return json.loads(message)
    raise AssertionError("never refused")


class Holding:
    """Says the switch is held every 20 ms, as the page does, until closed with its page."""

    def __init__(self, connection) -> None:
        self.connection = connection
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.connection.send(hand(True))
            time.sleep(0.02)

    def close_page(self) -> None:
        """The page goes, its switch held: no let-go message, only the socket closing."""
        self._stop.set()
        self._thread.join()
        self.connection.close()


def test_one_operator_drives_at_a_time_and_a_page_gone_lets_go(tmp_path):
    served = serve(tmp_path, "--profile", "scooter", "--web", "0", "--duration", "12")
    try:
        with connect(ws_url(served.base)) as first, connect(ws_url(served.base)) as second:
            assert json.loads(first.recv())["you"] == "web:1"
            assert json.loads(second.recv())["you"] == "web:2"
            first.send(json.dumps({"type": "arm"}))
            statuses_until(first, lambda s: s.get("state") == "ARMED")
            holding = Holding(first)
            moving = statuses_until(first, lambda s: s.get("holder") == "web:1" and s["measured_speed_mps"] > 0.1)
            assert moving["speed_mps"] > 0
            assert refused_while_trying(second)["why"] == "another operator holds the dead man's switch"
            holding.close_page()
            stopped = statuses_until(second, lambda s: s.get("type") == "status" and s["measured_speed_mps"] < 0.02)
            assert stopped["holder"] == ""
    finally:
        stderr = served.finish()
    report = json.loads(served.report.read_text())
    # The page's closing let go (test_operator.py has it on an injected clock), and the robot stopped.
    assert report["teleop"]["let_gos"] >= 1 and report["teleop"]["at_rest"] >= 1
    assert report["teleop"]["refused_updates"] >= 1
    assert report["web"]["connections"] == 2
    assert "Traceback" not in stderr


def test_when_the_network_drives_the_page_watches_and_its_stop_ends_the_run(tmp_path):
    served = serve(tmp_path, "--profile", "scooter", "--web", "0", "--duration", "30", command=())
    with connect(ws_url(served.base)) as page:
        assert json.loads(page.recv())["mode"] == "watch"
        statuses_until(page, lambda s: s.get("state") == "ARMED")
        page.send(hand(True))
        assert statuses_until(page, lambda s: s.get("type") == "refused")["why"].startswith("the network drives")
        page.send(json.dumps({"type": "stop"}))
    served.finish()
    report = json.loads(served.report.read_text())
    assert report["supervisor"]["stopped_because"] == "shutdown requested"
    assert report["duration_s"] < 25


def test_a_malformed_web_address_exits_2_in_one_line():
    result = subprocess.run(
        [NAVRUN, "--profile", "scooter", "--web", "localhost:http"], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 2
    assert result.stderr.strip() == "navrun: --web localhost:http: not [HOST:]PORT (8080, 0.0.0.0:8080)"


def test_the_page_pauses_and_resumes_the_recording(tmp_path):
    recording = tmp_path / "drive.mcap"
    served = serve(tmp_path, "--profile", "scooter", "--web", "0", "--duration", "8", "--record", str(recording))
    with connect(ws_url(served.base)) as page:
        assert json.loads(page.recv())["recording_possible"] is True
        statuses_until(page, lambda s: s.get("recording") is True)
        page.send(json.dumps({"type": "record", "on": False}))
        statuses_until(page, lambda s: s.get("recording") is False)
        time.sleep(1.0)
        page.send(json.dumps({"type": "record", "on": True}))
        statuses_until(page, lambda s: s.get("recording") is True)
    served.finish()
    report = json.loads(served.report.read_text())
    # The second it was paused is missing from the file, and nothing else.
    assert 0 < report["record"]["written"]["ticks"] < report["frames"] - 10


def test_a_page_from_another_site_may_not_open_the_websocket(tmp_path):
    served = serve(tmp_path, "--profile", "scooter", "--web", "0", "--duration", "4")
    with pytest.raises(InvalidStatus) as refused:
        connect(ws_url(served.base), origin="http://evil.example")
    assert refused.value.response.status_code == 403
    port = served.base.rsplit(":", 1)[1].rstrip("/")
    with connect(ws_url(served.base), origin=f"http://127.0.0.1:{port}") as page:  # the page's own
        assert json.loads(page.recv())["type"] == "hello"
    served.finish()
    assert json.loads(served.report.read_text())["web"]["refused_requests"] == 1
