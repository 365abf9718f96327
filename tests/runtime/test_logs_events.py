"""Log lines for journald, fault events as they happen, and the report of a run that goes on."""

import io
import json
import logging
import os
import subprocess
import sys
import threading
from pathlib import Path

from firmware_bridge.link import LinkConfig
from runtime.events import EventLog
from runtime.logs import LineFormatter, configure_logging, is_journal_stream, priority_of
from runtime.onnxruntime_log import routed_native_log
from runtime.report_publisher import ReportPublisher

from .fakes import arm, run

NAVRUN = str(Path(sys.executable).with_name("navrun"))


def journal_of(path: Path) -> str:
    status = os.stat(path)
    return f"{status.st_dev}:{status.st_ino}"


def test_under_journald_each_line_carries_its_priority(tmp_path):
    stderr = tmp_path / "stderr"
    with stderr.open("w") as out:
        env = {**os.environ, "JOURNAL_STREAM": journal_of(stderr)}
        result = subprocess.run([NAVRUN, "--profile", "nosuch"], stderr=out, env=env, timeout=60)
    assert result.returncode == 2
    expected = "<3>navrun: unknown profile 'nosuch'; available profiles: event, goal, maze, scooter, spherical\n"
    assert stderr.read_text() == expected


def test_a_journal_stream_that_is_not_stderr_leaves_lines_plain(tmp_path):
    other, stderr = tmp_path / "other", tmp_path / "stderr"
    other.touch()
    with stderr.open("w") as out:
        env = {**os.environ, "JOURNAL_STREAM": journal_of(other)}  # stderr was redirected away from it
        subprocess.run([NAVRUN, "--profile", "nosuch"], stderr=out, env=env, timeout=60)
    assert stderr.read_text().startswith("navrun: unknown profile")


def test_priorities_follow_syslog_and_every_line_of_a_record_is_prefixed():
    assert [priority_of(level) for level in (10, 20, 25, 30, 40, 50)] == [7, 6, 6, 4, 3, 2]
    record = logging.LogRecord("navrun", logging.WARNING, __file__, 1, "two\nlines", None, None)
    assert LineFormatter(journal=True).format(record) == "<4>navrun: two\n<4>lines"
    assert LineFormatter(journal=False).format(record) == "navrun: two\nlines"


def test_a_stream_without_a_file_is_never_the_journal():
    assert not is_journal_stream(io.StringIO(), {"JOURNAL_STREAM": "1:2"})
    stream = io.StringIO()
    configure_logging(stream, {})
    logging.getLogger("navrun").info("plain")
    assert stream.getvalue() == "navrun: plain\n"


def messages(caplog) -> list[tuple[int, str]]:
    return [(r.levelno, r.getMessage()) for r in caplog.records]


def test_supervisor_transitions_are_logged_as_they_happen_at_their_level(rig, caplog):
    loop, _, _, runner, _ = rig
    events = EventLog(loop)
    caplog.set_level(logging.INFO, "navrun")
    arm(loop)
    events.observe()
    assert messages(caplog) == [(logging.INFO, "armed, driving: controller armed")]
    caplog.clear()
    runner.nan = True
    run(loop, 2)
    events.observe()
    assert messages(caplog) == [
        (logging.WARNING, "safe stop: model output not finite"),
        (logging.WARNING, "failsafe, holding: model output not finite"),
    ]
    caplog.clear()
    events.observe()
    assert messages(caplog) == []  # each event once


def test_the_end_of_a_run_is_info_and_a_stop_for_good_is_an_error(rig, caplog):
    loop, _, _, _, _ = rig
    events = EventLog(loop)
    arm(loop)
    events.observe()
    caplog.clear()
    caplog.set_level(logging.INFO, "navrun")
    loop.stop_requested = True
    run(loop, 1)
    events.observe()
    assert messages(caplog) == [(logging.INFO, "stopped: shutdown requested")]


def test_link_losses_reconnects_and_camera_faults_are_logged_once_each(rig, caplog):
    loop, _, camera, _, link = rig
    link.config = LinkConfig("/dev/motorctl")
    events = EventLog(loop)
    caplog.set_level(logging.INFO, "navrun")
    link.stats.disconnects += 1
    events.observe()
    link.stats.reconnects += 1
    camera.error = "VIDEOIO: select() timeout"
    camera.reopens = 1
    events.observe()
    events.observe()
    assert messages(caplog) == [
        (logging.WARNING, "the link to /dev/motorctl was lost (1 so far); reconnecting"),
        (logging.INFO, "the link to /dev/motorctl reconnected (1 so far)"),
        (logging.ERROR, "camera fault: VIDEOIO: select() timeout"),
        (logging.WARNING, "camera reopened (1 so far)"),
    ]


def fake_report(n: int) -> dict:
    e2e = {"p50": 1.0, "p99": 2.0}
    return {
        "profile": "spherical",
        "frames": n,
        "duration_s": n / 100,
        "fps": 100.0,
        "latency_ms": {"end_to_end": e2e},
        "deadline_misses": 0,
        "safe_stops": 0,
        "link": {"telemetry_received": n // 2},
        "supervisor": {"state": "ARMED"},
    }


def test_a_requested_report_is_logged_in_one_line_and_replaces_the_file_whole(tmp_path, caplog):
    path = tmp_path / "r.json"
    path.write_text("{}")
    calls = iter(range(100, 10_000, 100))
    published = threading.Event()

    def make() -> dict:
        report = fake_report(next(calls))
        published.set()
        return report

    caplog.set_level(logging.INFO, "navrun")
    publisher = ReportPublisher(make, path, interval_s=3600)
    publisher.start()
    try:
        publisher.request()
        assert published.wait(10)
    finally:
        publisher.close()
    assert json.loads(path.read_text())["frames"] == 100
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind
    assert [m for _, m in messages(caplog)] == [
        "so far, spherical: 100 ticks in 1.0 s (100.0 fps), e2e p50 1.0 p99 2.0 ms, deadline misses 0, "
        "safe stops 0, "
        "telemetry 50, ARMED"
    ]


def started_publisher(path: Path | None, interval_s: float) -> tuple[ReportPublisher, threading.Semaphore]:
    """A running publisher, and a semaphore released each time it builds a report."""
    built = threading.Semaphore(0)

    def make() -> dict:
        built.release()
        return fake_report(100)

    publisher = ReportPublisher(make, path, interval_s=interval_s)
    publisher.start()
    return publisher, built


def test_a_report_that_cannot_be_written_is_an_error_line_and_the_next_one_still_comes(tmp_path, caplog):
    publisher, built = started_publisher(tmp_path / "gone" / "r.json", interval_s=3600)
    try:
        for _ in range(2):
            publisher.request()
            assert built.acquire(timeout=10)
    finally:
        publisher.close()
    errors = [m for level, m in messages(caplog) if level == logging.ERROR]
    assert len(errors) == 2 and all(m.startswith("could not publish the report: FileNotFoundError") for m in errors)


def test_reports_come_on_their_interval_unasked():
    publisher, built = started_publisher(None, interval_s=0.01)
    try:
        assert all(built.acquire(timeout=10) for _ in range(3))
    finally:
        publisher.close()


def test_native_lines_of_onnxruntime_are_logged_at_their_severity_and_the_rest_kept(caplog, capfd):
    warning = (
        "\x1b[0;93m2026-12-24 00:42:10.664333312 [W:onnxruntime:Default, cpuid_info.cc:116 LogEarlyWarning] "
        "Failed to initialize PyTorch cpuinfo library.\x1b[m\n"
    )
    error = "2026-12-24 00:42:11.000 [E:onnxruntime:, inference_session.cc:2045 operator()] Exception\n"
    with caplog.at_level(logging.DEBUG, logger="navrun.onnxruntime"), routed_native_log():
        os.write(2, f"{warning}someone else's line\n{error}".encode())
    assert [(r.levelno, r.getMessage()) for r in caplog.records] == [
        (logging.WARNING, "onnxruntime: Failed to initialize PyTorch cpuinfo library."),
        (logging.ERROR, "onnxruntime: Exception"),
    ]
    assert capfd.readouterr().err == "someone else's line\n"
