"""`navrun --profile P` end to end: synthetic camera, bundled model, simulated controller on a real pty.
(The simulated world, the bundled profiles' default camera, is tested in test_sim_drive.py.)"""

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from tests.waiting import wait_until

NAVRUN = str(Path(sys.executable).with_name("navrun"))
SYNTHETIC = "synthetic://"
REPORT_KEYS = [
    "profile",
    "rate_hz",
    "frames",
    "duration_s",
    "fps",
    "provider",
    "model",
    "latency_ms",
    "deadline_misses",
    "dropped_frames",
    "stale_frames_rejected",
    "safe_stops",
    "link",
]


def drive(tmp_path, *args, timeout=120):
    report = tmp_path / "r.json"
    result = subprocess.run(
        [NAVRUN, *args, "--report", str(report), "--quiet"], capture_output=True, text=True, timeout=timeout
    )
    return result, (json.loads(report.read_text()) if report.exists() else None)


def test_a_short_run_writes_the_whole_report(tmp_path):
    result, report = drive(tmp_path, "--profile", "spherical", "--camera", SYNTHETIC, "--frames", "200")
    assert result.returncode == 0, result.stderr
    assert set(REPORT_KEYS) <= set(report)
    assert set(report["model"]) >= {"path", "sha256", "arch"} and report["model"]["trained"] is True
    for series in ("end_to_end", "from_release"):
        assert set(report["latency_ms"][series]) == {"p50", "p99", "p999", "max"}
    assert set(report["latency_ms"]["stages"]) == {"capture", "preprocess", "infer", "filter", "actuate"}
    assert set(report["link"]) >= {"commands_sent", "telemetry_received", "crc_errors", "reconnects"}
    assert report["frames"] == 200 and report["link"]["telemetry_received"] > 0
    assert report["actions"]["DRIVE"] > 0
    # In real time on a shared machine a stall of a few periods is a budget overrun, and the loop
    # must stop for it; any other safe stop in this clean run is a fault.
    allowed = re.compile(r"controller armed|\d+ healthy ticks|\d+ consecutive deadline misses")
    reasons = [why for _, why in report["supervisor"]["transitions"]]
    assert all(allowed.fullmatch(why) for why in reasons), reasons
    assert "UNTRAINED" not in result.stderr


def test_a_disconnect_gives_a_safe_stop_a_reconnect_and_a_resumed_drive(tmp_path):
    # The disconnect must find the drive armed. Its time counts from the simulator's start, and
    # under two CPU hogs arming took more than 1 s in 2 runs of 3; at 2.5 s, 4 of 4 were armed.
    port = "sim://?fault=disconnect=2.5+0.5"
    result, report = drive(
        tmp_path, "--profile", "spherical", "--camera", SYNTHETIC, "--port", port, "--duration", "5.5"
    )
    assert result.returncode == 0, result.stderr
    assert report["safe_stops"] >= 1 and report["link"]["reconnects"] >= 1
    transitions = report["supervisor"]["transitions"]
    by_link = [i for i, (_, why) in enumerate(transitions) if why == "link unhealthy"]
    assert [transitions[i][0] for i in by_link] == ["DEGRADED", "FAILSAFE"]
    assert "ARMED" in [state for state, _ in transitions[by_link[-1] + 1 :]]  # it drove again
    # In real time on a shared machine a stall of a few periods is a budget overrun, and the loop
    # must stop for it, before the disconnect or after the re-arm (CI once ended a run in that
    # FAILSAFE); any other cause of a transition is a fault.
    allowed = re.compile(r"link unhealthy|controller armed|\d+ healthy ticks|\d+ consecutive deadline misses")
    assert all(allowed.fullmatch(why) for _, why in transitions), transitions


def _children(pid: int) -> list[int]:
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


class _Lines:
    """A process's stderr lines as they come, read on a thread of their own."""

    def __init__(self, stream) -> None:
        self.lines: list[str] = []
        self._thread = threading.Thread(target=lambda: self.lines.extend(iter(stream.readline, "")), daemon=True)
        self._thread.start()

    def count(self, text: str) -> int:
        return sum(text in line for line in list(self.lines))

    def joined(self) -> str:
        self._thread.join(timeout=10)
        return "".join(self.lines)


def test_killing_the_simulated_controller_mid_run(tmp_path):
    """Judged by what the run did, not by when: armed, the controller killed, re-armed by itself."""
    report_path = tmp_path / "r.json"
    proc = subprocess.Popen(
        [NAVRUN, "--profile", "scooter", "--camera", SYNTHETIC, "--report", str(report_path), "--quiet"],
        stderr=subprocess.PIPE,
        text=True,
    )
    log = _Lines(proc.stderr)
    try:
        assert wait_until(lambda: log.count("armed, driving") >= 1, 60), "never armed"
        for child in _children(proc.pid):
            os.kill(child, signal.SIGKILL)
        assert wait_until(lambda: log.count("armed, driving") >= 2, 60), "never armed again"
    finally:
        proc.terminate()
        proc.wait(timeout=60)
    assert proc.returncode == 0, log.joined()
    report = json.loads(report_path.read_text())
    assert report["port"]["simulator_restarts"] >= 1
    assert report["safe_stops"] >= 1 and report["link"]["reconnects"] >= 1
    states = [state for state, _ in report["supervisor"]["transitions"]]
    assert states[:2] == ["ARMED", "DEGRADED"] and states.count("ARMED") >= 2  # it drove again


def test_sigterm_commands_a_safe_stop_before_exit(tmp_path):
    report_path = tmp_path / "r.json"
    proc = subprocess.Popen(
        [NAVRUN, "--profile", "spherical", "--camera", SYNTHETIC, "--report", str(report_path), "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(4.0)  # start-up to a driving loop is about 1 s on an idle machine: 4x margin
    proc.send_signal(signal.SIGTERM)
    _, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 0, stderr
    report = json.loads(report_path.read_text())
    assert report["supervisor"]["transitions"][-1] == ["STOPPED", "shutdown requested"]
    # Any safe stop before it is one a loaded machine may cause: a stall past the budget.
    earlier = [why for state, why in report["supervisor"]["transitions"][:-1] if state == "DEGRADED"]
    assert all(re.fullmatch(r"\d+ consecutive deadline misses", why) for why in earlier), earlier
    assert report["actions"]["SAFE_STOP"] == len(earlier) + 1 and report["link"]["counters"]["estops_sent"] >= 1


def test_an_untrained_model_never_drives_a_real_port(tmp_path):
    untrained = tmp_path / "untrained.onnx"
    subprocess.run(
        [NAVRUN, "export", "--arch", "scooter", "--untrained", "--out", str(untrained)], check=True, timeout=120
    )
    result, report = drive(
        tmp_path, "--profile", "scooter", "--camera", SYNTHETIC, "--port", "/dev/ttyUSB9", "--model", str(untrained),
        "--frames", "10",
    )  # fmt: skip
    assert result.returncode == 2 and report is None
    assert "is untrained (its contract says so); refusing to drive /dev/ttyUSB9" in result.stderr
    assert "UNTRAINED" in subprocess.run(  # while the world, being simulated, may be driven with it
        [NAVRUN, "--profile", "scooter", "--model", str(untrained), "--sim-length", "3", "--lockstep", "--quiet"],
        capture_output=True, text=True, timeout=120,
    ).stderr  # fmt: skip


def test_an_unknown_profile_is_one_line_listing_the_profiles():
    result = subprocess.run([NAVRUN, "--profile", "nosuch"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    expected = "navrun: unknown profile 'nosuch'; available profiles: event, goal, maze, scooter, spherical"
    assert result.stderr.strip() == expected


def test_check_passes_on_the_defaults_and_lists_failures():
    for camera in ([], ["--camera", SYNTHETIC]):  # the simulated world, and the synthetic camera
        ok = subprocess.run(
            [NAVRUN, "check", "--profile", "spherical", *camera], capture_output=True, text=True, timeout=60
        )
        assert ok.returncode == 0, ok.stdout + ok.stderr
        assert ok.stdout.count("ok ") == 4
    bad = subprocess.run(
        [NAVRUN, "check", "--profile", "scooter", "--camera", "/nonexistent", "--port", "/dev/ttyNOPE"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert bad.returncode == 2
    assert "FAIL camera" in bad.stdout and "FAIL port" in bad.stdout and "ok  model" in bad.stdout


def _folder(tmp_path, frames: int) -> Path:
    import cv2
    import numpy as np

    folder = tmp_path / "frames"
    folder.mkdir()
    for i in range(frames):
        cv2.imwrite(str(folder / f"{i:04d}.png"), np.full((202, 202, 3), (i * 7) % 255, np.uint8))  # the profile's size
    return folder


def test_the_end_of_a_recording_ends_the_run_with_a_safe_stop_and_the_report(tmp_path):
    folder = _folder(tmp_path, 80)  # 0.8 s at the profile's 100 fps
    result, report = drive(tmp_path, "--profile", "spherical", "--camera", str(folder), "--duration", "30")
    assert result.returncode == 0, result.stderr
    assert report["supervisor"]["state"] == "STOPPED"
    assert report["supervisor"]["stopped_because"] == "the camera source ended"
    assert report["camera"]["ended"] is True and report["safe_stops"] == 1
    assert report["duration_s"] < 15  # it did not wait for --duration


def test_loop_replays_a_recording_round_and_round(tmp_path):
    folder = _folder(tmp_path, 20)  # 0.2 s at 100 fps; the run is 1.5 s
    result, report = drive(tmp_path, "--profile", "spherical", "--camera", str(folder), "--loop", "--frames", "150")
    assert result.returncode == 0, result.stderr
    assert report["frames"] == 150 and report["camera"]["ended"] is False
    assert report["frames_inferred"] > 20  # more frames than the folder holds; 150 ticks leave 7x margin


def test_a_link_slower_than_the_ttl_never_drives_and_says_why(tmp_path):
    # The first refusal reaches the host about 0.4 s in; the log line is checked at 1 s and 2 s.
    port = "sim://?fault=latency=80"
    result, report = drive(
        tmp_path, "--profile", "spherical", "--camera", SYNTHETIC, "--port", port, "--duration", "2.5"
    )
    assert result.returncode == 0, result.stderr
    assert report["link"]["late_rejected"] > 0 and report["supervisor"]["state"] == "STARTING"
    assert re.search(r"refuses commands as late: link latency ~8\d ms exceeds ttl 50 ms", result.stderr)
    assert report["link"]["late_cause"].startswith("link latency ~8")


def test_a_report_that_could_not_be_written_is_refused_before_the_run(tmp_path):
    missing = tmp_path / "nowhere" / "r.json"
    result = subprocess.run(
        [NAVRUN, "--profile", "spherical", "--report", str(missing)], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 2
    assert (
        result.stderr.strip()
        == f"navrun: --report {missing}: folder {missing.parent} does not exist or is not writable"
    )
