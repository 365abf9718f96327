"""`navrun --profile P` in the simulated world: the real loop drives the robot over the real serial
protocol, and the world's referee says how far it got."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import pytest

NAVRUN = str(Path(sys.executable).with_name("navrun"))
SIM_KEYS = {"seed", "style", "completion", "collisions", "result", "distance_m", "mean_abs_heading_error_deg",
            "forged_commands", "max_stop_latency_ms", "lockstep", "path"}  # fmt: skip


def drive(tmp_path, *args, timeout=300):
    report = tmp_path / "r.json"
    result = subprocess.run(
        [NAVRUN, *args, "--report", str(report), "--quiet"], capture_output=True, text=True, timeout=timeout
    )
    return result, (json.loads(report.read_text()) if report.exists() else None)


@pytest.mark.parametrize("profile", ["spherical", "scooter", "maze"])
def test_the_bundled_model_finishes_a_short_course_in_lockstep(tmp_path, profile):
    """What CI drives: the default, trained model on a held-out course seed, to the finish."""
    result, report = drive(tmp_path, "--profile", profile, "--lockstep", "--sim-seed", "0", "--sim-length", "20")
    assert result.returncode == 0, result.stderr
    sim = report["sim"]
    assert set(sim) >= SIM_KEYS
    assert sim["result"] == "finished" and sim["completion"] == 1.0 and sim["collisions"] == 0
    assert sim["lockstep"] is True and sim["forged_commands"] == 0
    # Each end's count of the bytes it wrote matched what came through at the other: the pty was
    # kept in step on every advance, with no wait given up.
    assert sim["in_step_advances"] > 100 and sim["late_host_bytes"] == 0 and sim["late_world_bytes"] == 0
    assert report["model"]["trained"] is True
    assert report["supervisor"]["stopped_because"] == "the simulated course is over"
    # The last line says how the drive went, and where its map is: beside the report.
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith("navrun: course seed 0, style default: finished, completion 1.000, 0 collisions")
    assert last.endswith(f"; map {tmp_path / 'r.png'}") and sim["map"] == str(tmp_path / "r.png")
    course_map = cv2.imread(sim["map"])
    assert course_map is not None and course_map.shape[0] > 300


def test_a_lockstep_run_repeats_exactly_even_beside_a_busy_loop(tmp_path):
    """The world's time passes only when navrun asks, and a command acts from its frame's time, so
    two runs of one course drive the same path to the millimetre and send the same commands."""
    args = ("--profile", "spherical", "--lockstep", "--sim-seed", "3", "--sim-length", "10")
    for run in ("a", "b"):
        (tmp_path / run).mkdir()
    first, first_report = drive(tmp_path / "a", *args)
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        second, second_report = drive(tmp_path / "b", *args)
    finally:
        busy.kill()
        busy.wait()
    assert first.returncode == second.returncode == 0, first.stderr + second.stderr
    one, other = first_report["sim"], second_report["sim"]
    assert len(one["path"]) > 50 and one["path"] == other["path"]
    assert (one["result"], one["time_s"], one["frames"]) == (other["result"], other["time_s"], other["frames"])
    assert first_report["link"]["commands_sent"] == second_report["link"]["commands_sent"]


def test_the_event_pipeline_repeats_its_taught_route_past_the_first_junctions_in_lockstep(tmp_path):
    """CI's event episode: 600 ticks (30 s) of repeat 0, about 15 m of the taught route. A shorter
    course is another maze, which was never taught, and the whole route is not asserted: the
    model collides at route cell 14 in 13 of 20 repeats (profiles/event.md)."""
    result, report = drive(tmp_path, "--profile", "event", "--lockstep", "--sim-seed", "0", "--frames", "600")
    assert result.returncode == 0, result.stderr
    sim = report["sim"]
    assert sim["result"] == "running" and sim["collisions"] == 0 and sim["forged_commands"] == 0
    assert sim["junctions_passed"] >= 3  # junctions at route cells 2, 3 and 6, each left by the taught branch
    assert report["model"]["trained"] is True and [m["name"] for m in report["pipeline"]] == ["depth", "path"]


def test_the_goal_model_reaches_the_target_view_of_room_2_in_lockstep(tmp_path):
    """CI's goal episode: from room 2's start to the goal's view, which the world hands the model
    in place of the profile's goal-target.png (room 0's), so reaching it shows the handoff too.
    A lockstep run repeats exactly, so this is the same drive in every run."""
    result, report = drive(tmp_path, "--profile", "goal", "--lockstep", "--sim-seed", "2")
    assert result.returncode == 0, result.stderr
    sim = report["sim"]
    assert sim["result"] == "finished" and sim["collisions"] == 0 and sim["forged_commands"] == 0
    assert report["model"]["trained"] is True


def test_any_seed_in_the_alt_style_writes_the_sim_section(tmp_path):
    result, report = drive(
        tmp_path, "--profile", "scooter", "--sim", "--sim-seed", "987654", "--sim-style", "alt", "--lockstep",
        "--sim-length", "15",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    sim = report["sim"]
    assert set(sim) >= SIM_KEYS
    assert sim["seed"] == 987654 and sim["style"] == "alt" and sim["result"] != "running"
    assert 0.0 <= sim["completion"] <= 1.0


def test_a_bad_style_is_one_line_and_exit_2(tmp_path):
    result, report = drive(tmp_path, "--profile", "scooter", "--sim-style", str(tmp_path / "nope.toml"))
    assert result.returncode == 2 and report is None
    assert result.stderr.strip().splitlines()[-1] == f"navrun: style file {tmp_path / 'nope.toml'} does not exist"


def test_a_real_port_with_the_world_camera_is_refused(tmp_path):
    result, _ = drive(tmp_path, "--profile", "scooter", "--port", "/dev/ttyUSB9")
    assert result.returncode == 2
    assert "the simulated world, which brings its own controller" in result.stderr


def _world_pid(navrun_pid: int, deadline_s: float) -> int:
    deadline = time.monotonic() + deadline_s
    while time.monotonic() < deadline:
        out = subprocess.run(["ps", "-o", "pid=,args=", "--ppid", str(navrun_pid)], capture_output=True, text=True)
        for line in out.stdout.splitlines():
            pid, _, args = line.strip().partition(" ")
            if "sim" in args:
                return int(pid)
        time.sleep(0.1)
    raise AssertionError("no world process")


@pytest.mark.parametrize("lockstep", [False, True])
def test_a_world_that_dies_is_a_camera_and_link_fault_not_a_hang(tmp_path, lockstep):
    report_path = tmp_path / "r.json"
    proc = subprocess.Popen(
        # Creeping, so the course outlasts the test whatever the model steers.
        [NAVRUN, "--profile", "scooter", "--set", "actuation.speed_mps=0.05", "--report", str(report_path),
         "--quiet", *(["--lockstep"] if lockstep else [])],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    world = _world_pid(proc.pid, 30)
    # Start-up to driving is about 1 s on an idle machine; 3 s leaves margin, and either way the kill
    # must end the run: before driving as well as after.
    time.sleep(3.0)
    os.kill(world, signal.SIGKILL)
    # The camera notices the dead world at its next read; the lockstep wait gives up at once too.
    try:
        _, stderr = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()  # a hung navrun runs SCHED_FIFO: left alive, it would starve every later test
        proc.communicate()
        raise
    assert proc.returncode == 1, stderr
    assert "the camera failed: the simulated world's process exited" in stderr
    report = json.loads(report_path.read_text())
    assert report["camera"]["ended"] is True
    assert report["supervisor"]["state"] == "STOPPED"
    assert report["sim"]["error"] == "the world process left no summary"


def _world_of(pid: int) -> int:
    """The simulated world's process, navrun's child."""
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        for task in Path(f"/proc/{pid}/task").iterdir():
            children = (task / "children").read_text().split()
            if children:
                return int(children[0])
        time.sleep(0.05)
    raise AssertionError("navrun started no world")


def test_an_event_course_repeats_beside_a_busy_loop_and_a_world_that_stalls_for_seconds(tmp_path):
    """A cold start (a first import, a cache being written) can hold the world for seconds. A
    lockstep run waits for it, whatever the stall: it once gave up after 2 s, went on in real time,
    and drove another path."""
    args = ("--profile", "event", "--sim", "--lockstep", "--sim-seed", "0", "--quiet")
    for run in ("alone", "stalled"):
        (tmp_path / run).mkdir()
    alone, alone_report = drive(tmp_path / "alone", *args)
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    report = tmp_path / "stalled" / "r.json"
    try:
        proc = subprocess.Popen(
            [NAVRUN, *args, "--report", str(report)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
        )
        world = _world_of(proc.pid)
        time.sleep(1.5)  # into the course
        os.kill(world, signal.SIGSTOP)
        time.sleep(3.0)
        os.kill(world, signal.SIGCONT)
        _, stderr = proc.communicate(timeout=300)
    finally:
        busy.kill()
        busy.wait()
    assert alone.returncode == proc.returncode == 0, alone.stderr + stderr
    one, other = alone_report["sim"], json.loads(report.read_text())["sim"]
    assert len(one["path"]) > 100 and one["path"] == other["path"]
    assert (one["result"], one["time_s"], one["frames"]) == (other["result"], other["time_s"], other["frames"])
