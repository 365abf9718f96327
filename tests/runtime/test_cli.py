"""The `navrun` console script as a user runs it."""

import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from firmware_bridge.faults import FaultSpec
from firmware_bridge.simulator.process import SimulatorProcess, simulator_command

NAVRUN = str(Path(sys.executable).with_name("navrun"))


def navrun(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([NAVRUN, *args], capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)


def test_list_profiles():
    result = navrun("--list-profiles")
    assert result.returncode == 0
    assert [line.split()[0] for line in result.stdout.splitlines()] == ["event", "goal", "maze", "scooter", "spherical"]


def test_no_command_prints_usage_and_the_commands():
    result = navrun()
    assert result.returncode == 2
    for command in ("sim-controller", "hil", "bench-link"):
        assert f"navrun {command}" in result.stderr


def test_unknown_profile_is_one_line_and_exit_2():
    result = navrun("hil", "--profile", "nosuch", "--duration", "1")
    assert result.returncode == 2
    expected = "navrun hil: unknown profile 'nosuch'; available profiles: event, goal, maze, scooter, spherical"
    assert result.stderr.strip() == expected


def test_bad_fault_spec_is_one_line_and_exit_2():
    result = navrun("sim-controller", "--profile", "scooter", "--fault", "flp=0.1")
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and "did you mean 'flip'" in result.stderr


def test_sim_controller_prints_its_pty_first_and_stops_on_sigterm(tmp_path):
    history = tmp_path / "history.jsonl"
    proc = subprocess.Popen(
        [NAVRUN, "sim-controller", "--profile", "scooter", "--history", str(history)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        first = proc.stdout.readline().strip()
        assert first.startswith("PTY ")
        path = Path(first[4:])
        assert path.is_symlink() and os.readlink(path).startswith("/dev/pts/")
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
    assert not path.exists()  # the link is removed with the simulator
    assert json.loads(history.read_text().splitlines()[0])["kind"] == "boot"  # a JSON line per event


def test_the_issue_scenario_passes_every_safety_check(tmp_path):
    report_path = tmp_path / "r.json"
    result = navrun(
        "hil",
        "--profile",
        "scooter",
        "--fault",
        "flip=0.01,drop=0.01,garbage=0.01,disconnect=2+1,reset=5,host_stall=7+1",
        # Driving again after the last fault (the stall, 7 to 8 s) takes the link back up, an arm,
        # and 500 ms of commands in a row, any of which this line can break: at 1 % per byte
        # dropped and 1 % flipped, about 30 % of the 17-byte DRIVE frames are lost, and the
        # controller trips on about 3 % of ticks (4 or 5 unforced trips in 10 s). In 3 runs of
        # 10 s one had not driven again 2 s after the stall, as CI once saw; so the run goes on
        # 5 s past it (4 of 4 runs passed).
        "--duration",
        "13",
        "--report",
        str(report_path),
    )
    assert result.returncode == 0, result.stderr
    report = json.loads(report_path.read_text())
    assert report["forged_commands"] == 0
    assert report["reconnects"] >= 1
    assert report["failsafe_trips"] >= 1
    assert report["max_stop_latency_ms"] <= 220
    for key in ("commands_sent", "commands_applied", "crc_errors", "stop_trials", "checks"):
        assert key in report


def test_a_failed_check_exits_1(tmp_path):
    # The port vanishes for good, so the link never reconnects: the recovery check fails. Whether
    # the drive had armed before 0.8 s depends on how fast the simulator started, so other checks
    # may fail beside it.
    result = navrun("hil", "--profile", "spherical", "--fault", "disconnect=0.8+60", "--duration", "2", "--quiet")
    assert result.returncode == 1
    line = result.stderr.strip().splitlines()[-1]
    assert line.startswith("hil: FAILED checks: ")
    assert "reconnected_after_disconnect" in line.removeprefix("hil: FAILED checks: ").split(", ")


def test_latency_beyond_the_ttl_passes_with_its_cause_in_one_line():
    result = navrun("hil", "--profile", "spherical", "--fault", "latency=80", "--duration", "2", "--quiet")
    assert result.returncode == 0, result.stderr
    assert re.search(r"late: link latency ~8\d ms exceeds ttl 50 ms\n", result.stdout)


def test_a_command_whose_extra_is_missing_names_the_extra(monkeypatch, capsys):
    from importlib.metadata import EntryPoint

    from runtime import cli

    def load_without_torch(self):
        raise ModuleNotFoundError("No module named 'torch'", name="torch")

    monkeypatch.setattr(EntryPoint, "load", load_without_torch)
    assert cli.main(["export", "--untrained", "--arch", "model2", "--out", "m.onnx"]) == 2
    assert capsys.readouterr().err.strip() == (
        "navrun export: needs torch which is not installed; install it with: pip install 'navrun[export]'"
    )


def test_export_usage_errors_exit_2(tmp_path):
    result = navrun("export", "--untrained", "--out", str(tmp_path / "m.onnx"))
    assert result.returncode == 2 and result.stderr.strip() == "navrun export: --untrained needs --arch"


def test_dataset_tools_run_from_the_cli(tmp_path):
    from tests.export.synthetic import write_fisheye_dataset

    write_fisheye_dataset(tmp_path / "base", sequences=2, frames=3, k=3)
    result = navrun("dataset", "synthesize", "--in", str(tmp_path / "base"), "--out", str(tmp_path / "syn"))
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "syn" / "labels.csv").read_text().count("\n") == 1 + 6 * 5
    stats = navrun("dataset", "stats", "--in", str(tmp_path / "syn"))
    assert stats.returncode == 0 and json.loads(stats.stdout)["frames"] == 30
    preview = navrun(
        "dataset", "preview", "--in", str(tmp_path / "syn"), "--arch", "model2", "--out", str(tmp_path / "p")
    )
    assert preview.returncode == 0 and len(list((tmp_path / "p").glob("*.png"))) == 20


def test_the_simulator_gets_the_profile_layers(tmp_path):
    """A plant override on the command line reaches the simulated controller too, and its refusal
    comes back as the configuration error it is: one line, no 'did not start' wrapper."""
    command = simulator_command("scooter", tmp_path, FaultSpec(), 0, 0, sets=['plant.kind="hovercraft"'])
    with pytest.raises(ValueError, match=r"plant\.kind must be one of") as error:
        SimulatorProcess(command, tmp_path).start()
    assert "\n" not in str(error.value)


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (
            ("--profile", "scooter", "--sim-length", "400"),
            "course length 400 m: a corridor world builds courses of up to 84 m",
        ),
        (("--profile", "goal", "--sim-length", "30"), "course length 30 m: a room world's course has no length to set"),
        (
            ("--profile", "scooter", "--camera", "synthetic://", "--port", "sim://", "--sim-seed", "3"),
            "--sim-seed: only the simulated world takes this, and camera synthetic:// is not it",
        ),
    ],
)
def test_a_world_option_that_cannot_apply_is_refused_in_one_line(args, expected):
    """Not a course of another length, or a run that ignores the option."""
    result = navrun(*args, "--frames", "5", "--quiet")
    assert result.returncode == 2, result.stderr
    errors = [line for line in result.stderr.splitlines() if "provider fallback" not in line]
    assert len(errors) == 1 and expected in errors[0], result.stderr
