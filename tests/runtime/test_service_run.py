"""navrun under a fake systemd: a real run, a real notify socket, a real simulated controller on a pty."""

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import pytest

from firmware_bridge.simulator.history import SimHistory

NAVRUN = str(Path(sys.executable).with_name("navrun"))
WATCHDOG_USEC = 400_000  # pings at most every 0.2 s


class NotifyListener:
    """What systemd would receive on $NOTIFY_SOCKET, each message with its CLOCK_MONOTONIC arrival."""

    def __init__(self, address: str) -> None:
        self.address = address
        self.socket = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.socket.bind("\0" + address[1:] if address.startswith("@") else address)
        self.socket.settimeout(0.2)
        self.messages: list[tuple[int, dict[str, str]]] = []
        self._stop = False
        self._thread = threading.Thread(target=self._receive, daemon=True)
        self._thread.start()

    def _receive(self) -> None:
        while not self._stop:
            try:
                data = self.socket.recv(4096)
            except TimeoutError:
                continue
            fields = dict(line.partition("=")[::2] for line in data.decode().splitlines())
            self.messages.append((time.monotonic_ns(), fields))

    def wait_for(self, key: str, count: int = 1, timeout_s: float = 60) -> None:
        deadline = time.monotonic() + timeout_s
        while sum(key in m for _, m in self.messages) < count:
            assert time.monotonic() < deadline, f"no {count} x {key} in {self.messages}"
            time.sleep(0.05)

    def keys(self) -> list[str]:
        """The message kinds in order: READY, WATCHDOG, STOPPING, or STATUS for a status alone."""
        kinds = ("READY", "STOPPING", "WATCHDOG")
        return [next((k for k in kinds if k in m), "STATUS") for _, m in self.messages]

    def close(self) -> None:
        self._stop = True
        self._thread.join()
        self.socket.close()


@pytest.fixture
def controller(tmp_path):
    history = tmp_path / "history.jsonl"
    proc = subprocess.Popen(
        [NAVRUN, "sim-controller", "--profile", "spherical", "--history", str(history)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    first = proc.stdout.readline().strip()
    assert first.startswith("PTY "), first
    yield first[4:], history, proc
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=10)


@pytest.mark.parametrize("form", ["path", "abstract"])
def test_a_run_under_systemd_is_ready_pings_reports_and_stops_safely_on_sigterm(tmp_path, controller, form):
    port, history_path, controller_proc = controller
    address = str(tmp_path / "notify") if form == "path" else f"@navrun-test-{uuid.uuid4().hex}"
    listener = NotifyListener(address)
    report_path = tmp_path / "r.json"
    env = {**os.environ, "NOTIFY_SOCKET": address, "WATCHDOG_USEC": str(WATCHDOG_USEC)}
    proc = subprocess.Popen(
        [NAVRUN, "--profile", "spherical", "--camera", "synthetic://", "--port", port, "--report", str(report_path)],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        listener.wait_for("READY")
        listener.wait_for("WATCHDOG", count=3)
        listener.wait_for("STATUS", count=2)  # READY's, then the loop's once a second
        proc.send_signal(signal.SIGUSR1)
        deadline = time.monotonic() + 30
        while not report_path.exists():  # the report while the run goes on
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.05)
        assert json.loads(report_path.read_text())["profile"] == "spherical"
        # Before the signal: navrun's STOPPING and its safe stop both come after this. (The time the
        # listener gets STOPPING is no bound: on a loaded machine it can be late by a second.)
        terminated_ns = time.monotonic_ns()
        proc.send_signal(signal.SIGTERM)
        _, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        listener.close()
    assert proc.returncode == 0, stderr
    keys = listener.keys()
    assert keys[0] == "READY" and "STOPPING" in keys, keys
    stopping = keys.index("STOPPING")
    assert keys[1:stopping].count("WATCHDOG") >= 3 and "STATUS" in keys[1:stopping], keys
    ready = listener.messages[0][1]
    assert ready["STATUS"].startswith("driving spherical")
    running = [m["STATUS"] for _, m in listener.messages[1:stopping] if "STATUS" in m]
    assert all(" fps, " in s and "deadline misses" in s for s in running), running
    assert "so far, spherical:" in stderr  # SIGUSR1's summary line
    assert "navrun: spherical:" in stderr and "ticks in" in stderr  # and the final one

    # The safe stop reached the controller after SIGTERM, and the report says so.
    controller_proc.send_signal(signal.SIGTERM)
    assert controller_proc.wait(timeout=10) == 0
    stops = [e for e in SimHistory.load(history_path).of_kind("stop") if e["reason"] == "ESTOP"]
    assert any(e["t_ns"] >= terminated_ns for e in stops), (terminated_ns, stops)
    report = json.loads(report_path.read_text())
    assert report["supervisor"]["transitions"][-1] == ["STOPPED", "shutdown requested"]
    assert report["service"]["notify"]["errors"] == 0 and report["service"]["watchdog_pings"] >= 3


def test_without_notify_socket_the_run_is_the_same_and_says_nothing_of_systemd(tmp_path, controller):
    port, _, _ = controller
    env = {k: v for k, v in os.environ.items() if k not in ("NOTIFY_SOCKET", "WATCHDOG_USEC")}
    report_path = tmp_path / "r.json"
    command = [NAVRUN, "--profile", "spherical", "--camera", "synthetic://", "--port", port, "--frames", "100"]
    result = subprocess.run(
        [*command, "--report", str(report_path)],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
        stdin=subprocess.DEVNULL,
    )
    assert result.returncode == 0, result.stderr
    report = json.loads(report_path.read_text())
    assert report["service"] == {"notify": {"socket": None, "sent": 0, "errors": 0, "last_error": ""},
                                 "watchdog_pings": 0}  # fmt: skip
    assert "notify" not in result.stderr and "\r" not in result.stderr and "\x1b" not in result.stderr


def _children(pid: int) -> set[int]:
    """The processes whose parent is pid, from /proc."""
    found = set()
    for task in Path(f"/proc/{pid}/task").iterdir():
        found.update(int(child) for child in (task / "children").read_text().split())
    return found


def test_unit_wide_sigusr1_and_sighup_leave_the_world_alive_then_stop_safely(tmp_path):
    """systemd signals every process of the unit; a terminal's hangup, its whole process group."""
    address = str(tmp_path / "notify")
    listener = NotifyListener(address)
    report_path = tmp_path / "r.json"
    env = {**os.environ, "NOTIFY_SOCKET": address, "WATCHDOG_USEC": str(WATCHDOG_USEC)}
    proc = subprocess.Popen(
        [NAVRUN, "--profile", "scooter", "--sim", "--no-lockstep", "--report", str(report_path)],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        start_new_session=True,  # its own process group, which stands in for the unit's cgroup
    )
    try:
        listener.wait_for("READY")
        world = _children(proc.pid)
        assert world, "the world process is not running"
        os.killpg(proc.pid, signal.SIGUSR1)
        deadline = time.monotonic() + 30
        while not report_path.exists():
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.05)
        assert proc.poll() is None and _children(proc.pid) == world
        watchdogs = sum("WATCHDOG" in m for _, m in listener.messages)
        listener.wait_for("WATCHDOG", count=watchdogs + 2)  # still driving
        os.killpg(proc.pid, signal.SIGHUP)
        _, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        listener.close()
    assert proc.returncode == 0, stderr
    assert "so far, scooter:" in stderr
    report = json.loads(report_path.read_text())
    assert "error" not in report["sim"] and report["sim"]["result"], report["sim"]
    assert report["supervisor"]["transitions"][-1] == ["STOPPED", "shutdown requested"]
    assert report["link"]["reconnects"] == 0


def test_the_report_gives_the_cpu_affinity_in_effect_not_the_profiles(tmp_path):
    """A unit's CPUAffinity= pins navrun without the profile saying so."""
    report_path = tmp_path / "r.json"
    command = [NAVRUN, "--profile", "scooter", "--camera", "synthetic://", "--port", "sim://", "--frames", "20"]
    result = subprocess.run(
        [*command, "--quiet", "--report", str(report_path)],
        capture_output=True,
        text=True,
        timeout=120,
        stdin=subprocess.DEVNULL,
        preexec_fn=lambda: os.sched_setaffinity(0, {0}),  # as CPUAffinity=0 does before exec
    )
    assert result.returncode == 0, result.stderr
    realtime = json.loads(report_path.read_text())["realtime"]
    assert realtime["cpu_affinity"] == "0 (inherited: the profile sets none)", realtime
    assert realtime["sched_fifo"].startswith(("priority 50", "off (priority 50 asked, skipped: ")), realtime


def test_onnxruntimes_own_lines_reach_the_journal_at_their_priority_without_colour(tmp_path):
    stderr_path = tmp_path / "stderr"
    with stderr_path.open("w") as stderr:
        status = os.fstat(stderr.fileno())
        env = {**os.environ, "JOURNAL_STREAM": f"{status.st_dev}:{status.st_ino}"}
        result = subprocess.run(
            [NAVRUN, "check", "--profile", "scooter", "--set", 'model.log_level="info"'],
            stdout=subprocess.DEVNULL,
            stderr=stderr,
            env=env,
            timeout=120,
            stdin=subprocess.DEVNULL,
        )
    text = stderr_path.read_text()
    assert result.returncode == 0, text
    ort = [line for line in text.splitlines() if "onnxruntime: " in line]
    assert len(ort) > 3 and all(line.startswith("<6>navrun: onnxruntime: ") for line in ort), ort
    assert "\x1b" not in text and all(line.startswith("<") for line in text.splitlines()), text
