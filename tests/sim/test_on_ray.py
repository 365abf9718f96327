"""`--ray ADDRESS` on a Ray head started here. `navrun eval`: the same table as a local run, course by
course, and a worker killed under its course has the course driven again and counted. `navrun
dataset sim`: the same frames, file for file, with a driver model shipped to the workers."""

import hashlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from tests.waiting import wait_until

NAVRUN = str(Path(sys.executable).with_name("navrun"))
RAY = str(Path(sys.executable).with_name("ray"))
TASK_TITLE = "ray::_drive_in_task"  # the process title Ray gives a worker running a course
# The table's columns and the rows' scores; not wall time or latency, which no two runs share.
SCORES = ("seed", "result", "completion", "collisions", "distance_m", "mean_abs_heading_error_deg",
          "forged_commands", "deadline_misses", "safe_stops")  # fmt: skip


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture(scope="module")
def ray_head():
    """A head of its own (port, folder, process group), so that stopping it stops no other Ray."""
    port = _free_port()
    folder = tempfile.mkdtemp(prefix="rt", dir="/tmp")  # Ray's socket paths must stay short
    head = subprocess.Popen(
        [RAY, "start", "--head", "--port", str(port), "--num-cpus", "2", "--include-dashboard", "false",
         "--disable-usage-stats", "--temp-dir", folder, "--block"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL, start_new_session=True,
    )  # fmt: skip
    try:
        yield f"127.0.0.1:{port}"
    finally:
        os.killpg(head.pid, signal.SIGKILL)  # `ray stop` would stop every Ray on the machine
        head.wait()
        shutil.rmtree(folder, ignore_errors=True)


def _eval(tmp_path: Path, name: str, *extra: str) -> tuple[subprocess.CompletedProcess, dict]:
    out = tmp_path / name
    result = subprocess.run([NAVRUN, "eval", "--profile", "scooter", "--seeds", "3..6", "--sim-length", "12",
                             "--out", str(out), *extra], capture_output=True, text=True, timeout=600)  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    return result, json.loads((out / "summary.json").read_text())


def _scores(summary: dict) -> list[dict]:
    return [{key: course[key] for key in SCORES} for course in summary["courses"]]


def _task_workers() -> list[int]:
    workers = []
    for entry in Path("/proc").iterdir():
        try:
            if entry.name.isdigit() and (entry / "cmdline").read_bytes().startswith(TASK_TITLE.encode()):
                workers.append(int(entry.name))
        except OSError:  # gone while looked at
            continue
    return workers


def test_ray_drives_the_same_courses_as_here_and_drives_again_a_course_whose_worker_died(tmp_path, ray_head):
    local, here = _eval(tmp_path, "here", "--jobs", "2")
    remote, on_ray = _eval(tmp_path, "ray", "--ray", ray_head)
    assert _scores(on_ray) == _scores(here)
    table = local.stdout.split("\nwrote ")[0]
    assert remote.stdout.split("\nwrote ")[0] == table
    assert on_ray["retries"] == 0 and all(course["attempts"] == 1 for course in on_ray["courses"])
    for seed in (3, 6):  # each report and log came back by value, to where a local run leaves them
        assert json.loads((tmp_path / "ray" / f"seed{seed}.json").read_text())["sim"]["seed"] == seed
        assert "ticks in" in (tmp_path / "ray" / f"seed{seed}.log").read_text()

    out = tmp_path / "killed"
    before = set(Path(tempfile.gettempdir()).glob("navrun-seed4-*"))
    running = subprocess.Popen([NAVRUN, "eval", "--profile", "scooter", "--seeds", "4", "--sim-length", "12",
                                "--ray", ray_head, "--out", str(out)], stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        assert wait_until(lambda: bool(_task_workers()), timeout=120, poll_s=0.02), "no worker took the course"
        for pid in _task_workers():
            os.kill(pid, signal.SIGKILL)
        stdout, stderr = running.communicate(timeout=300)
    finally:
        running.kill()
        # The killed task's folder, which its worker died before removing (docs/sim.md says so)
        for left in set(Path(tempfile.gettempdir()).glob("navrun-seed4-*")) - before:
            shutil.rmtree(left, ignore_errors=True)
    assert running.returncode == 0, stdout + stderr
    killed = json.loads((out / "summary.json").read_text())
    assert killed["retries"] == 1 and killed["courses"][0]["attempts"] == 2
    assert _scores(killed) == [row for row in _scores(here) if row["seed"] == 4]
    assert "1 course driven again after a Ray worker died under it" in stdout


def _dataset(folder: Path) -> list[tuple[str, str, str]]:
    """Each labels.csv row with its frame's path made relative and its bytes' hash."""
    rows = []
    for line in (folder / "labels.csv").read_text().splitlines()[1:]:
        frame, *rest = line.split(",")
        path = Path(frame) if Path(frame).is_absolute() else folder / frame
        rows.append((str(path.relative_to(folder)), ",".join(rest), hashlib.sha256(path.read_bytes()).hexdigest()))
    return rows


def test_ray_records_the_same_dataset_as_here_with_the_driver_model_shipped(tmp_path, ray_head):
    driver = Path(__file__).parents[2] / "profiles" / "scooter.onnx"
    common = ["dataset", "sim", "--profile", "scooter", "--seeds", "3..4", "--length", "12", "--driver", str(driver)]
    for name, extra in (("here", ["--jobs", "2"]), ("ray", ["--ray", ray_head])):
        result = subprocess.run([NAVRUN, *common, "--out", str(tmp_path / name), *extra], capture_output=True,
                                text=True, timeout=600)  # fmt: skip
        assert result.returncode == 0, result.stdout + result.stderr
    here, on_ray = _dataset(tmp_path / "here"), _dataset(tmp_path / "ray")
    assert len(here) > 20 and on_ray == here
    assert json.loads((tmp_path / "ray" / "dataset.json").read_text()) == json.loads(
        (tmp_path / "here" / "dataset.json").read_text()
    )
