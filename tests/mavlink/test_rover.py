"""navrun driving ArduPilot's own Rover firmware (SITL) over MAVLink, as a user runs it."""

import json
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from firmware_bridge.mavlink.sitl import GroundStation
from tests.mavlink.conftest import MODE_GUIDED, MODE_LOITER, MODE_MANUAL

NAVRUN = str(Path(sys.executable).with_name("navrun"))


def navrun(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run([NAVRUN, *args], capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL)


def drive(url: str, report: Path, *extra: str, duration: float = 8.0) -> subprocess.Popen[str]:
    command = [NAVRUN, "--profile", "scooter", "--camera", "synthetic://", "--port", url, "--quiet"]
    command += ["--duration", str(duration), "--report", str(report), *extra]
    return subprocess.Popen(
        command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def driving(station: GroundStation) -> bool:
    return station.armed and station.mode == MODE_GUIDED and station.speed > 0.5


def test_navrun_drives_the_rover_and_stops_it_in_loiter_when_it_ends(rover, ground_station, tmp_path):
    report_path = tmp_path / "run.json"
    run = drive(rover.url, report_path)
    assert ground_station.wait_for(lambda: driving(ground_station), timeout=15), run.stderr
    start = ground_station.position
    assert run.wait(timeout=30) == 0, run.stderr.read() if run.stderr else ""
    # navrun's shutdown stop: LOITER, which brakes and takes no more targets.
    assert ground_station.wait_for(lambda: ground_station.mode == MODE_LOITER and ground_station.speed < 0.05, 10)
    report = json.loads(report_path.read_text())
    vehicle = report["vehicle"]
    assert vehicle["guard"] == {"trips": 0}  # the guard runs and never had to stop it
    assert vehicle["stop_ack_ms"]["n"] >= 1  # the vehicle accepted the stop
    assert report["supervisor"]["transitions"][0] == ["ARMED", "controller armed"]
    moved = ((ground_station.position[0] - start[0]) ** 2 + (ground_station.position[1] - start[1]) ** 2) ** 0.5
    assert moved > 1.0


def test_a_killed_navrun_is_stopped_by_the_guard_on_the_vehicle(rover, ground_station, tmp_path):
    run = drive(rover.url, tmp_path / "run.json", duration=60)
    try:
        assert ground_station.wait_for(lambda: driving(ground_station), timeout=15)
        run.send_signal(signal.SIGKILL)
        run.wait(timeout=10)
        # GUIDED alone would keep the last target 3 s; the guard stops it once the targets expire.
        assert ground_station.wait_for(lambda: ground_station.mode == MODE_LOITER, timeout=3)
        assert ground_station.wait_for(lambda: ground_station.speed < 0.05, timeout=10)
        said = [text for text in ground_station.texts if text.startswith("navrun guard: no target for")]
        assert len(said) == 1 and said[0].endswith("ms, LOITER")
    finally:
        run.kill()
        run.wait()


def test_a_mode_change_by_someone_else_leaves_navrun_stopped(rover, ground_station, tmp_path):
    report_path = tmp_path / "run.json"
    run = drive(rover.url, report_path, duration=10)
    assert ground_station.wait_for(lambda: driving(ground_station), timeout=15)
    ground_station.set_mode(MODE_MANUAL)  # the person with the transmitter takes over
    assert run.wait(timeout=30) == 0
    _, stderr = run.communicate()
    assert "the vehicle left driving for MANUAL, armed: not navrun's doing" in stderr
    report = json.loads(report_path.read_text())
    assert report["supervisor"]["state"] == "STOPPED"
    assert "OVERRIDDEN" in report["supervisor"]["stopped_because"]
    assert report["actions"]["ARM"] == 1  # never re-armed
    ground_station.pump(1.0)
    assert ground_station.mode == MODE_MANUAL  # navrun's shutdown did not take it back


def test_a_holonomic_profile_is_refused_on_a_rover_that_cannot_strafe(rover):
    result = navrun("--profile", "goal", "--camera", "synthetic://", "--port", rover.url, "--frames", "5", "--quiet")
    assert result.returncode == 2
    assert re.search(r"the profile strafes .* FRAME_TYPE 0 cannot", result.stderr), result.stderr


def test_a_port_where_no_autopilot_answers_fails_in_one_line(tmp_path):
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen()
        accepted: list[socket.socket] = []
        threading.Thread(target=lambda: accepted.append(server.accept()[0]), daemon=True).start()
        url = f"mavlink:tcp:127.0.0.1:{server.getsockname()[1]}"
        result = navrun("--profile", "scooter", "--camera", "synthetic://", "--port", url, "--frames", "5")
    assert result.returncode == 1
    errors = [line for line in result.stderr.splitlines() if "provider fallback" not in line]
    assert len(errors) == 1 and f"no HEARTBEAT from an autopilot on {url} within 3 s: check the address" in errors[0]


def test_a_malformed_mavlink_url_exits_2_in_one_line():
    result = navrun(
        "--profile", "scooter", "--camera", "synthetic://", "--port", "mavlink:tcp:nowhere", "--frames", "5"
    )
    assert result.returncode == 2
    assert result.stderr.strip() == (
        "navrun: --port mavlink:tcp:nowhere: not a MAVLink port; use mavlink:tcp:HOST:PORT, "
        "mavlink:udpin:HOST:PORT, mavlink:udpout:HOST:PORT or mavlink:/dev/PORT?baud=N"
    )


def hil(url: str, report: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    return navrun("hil", "--profile", "scooter", "--port", url, "--report", str(report), "--quiet", *extra, timeout=120)


def test_hil_on_the_rover_arms_drives_as_asked_and_stops_on_silence_and_on_navruns_stop(rover, tmp_path):
    result = hil(rover.url, tmp_path / "hil.json")
    report = json.loads((tmp_path / "hil.json").read_text())
    checks = report["checks"]
    # The acknowledgement's bound is a host's timing, which a benchmark reports; the rest is the vehicle's.
    timed = {"safe_stop_acknowledged_in_time"}
    assert {name: ok for name, ok in checks.items() if name not in timed} == {
        "no_motion_while_disarmed": True,
        "armed": True,
        "drove_as_commanded": True,
        "stopped_on_silence": True,
        "armed_again": True,
        "drove_after_rearm": True,
        "no_motion_after_safe_stop": True,
    }, result.stderr
    assert result.returncode == (0 if all(checks.values()) else 1)
    assert report["silence"]["stop_mode"] == "LOITER"
    assert report["vehicle"]["armed"] is False  # hil leaves it disarmed


def test_hil_fails_a_rover_without_the_guard_which_navrun_does_not_arm(rover_without_guard, tmp_path):
    result = hil(rover_without_guard.url, tmp_path / "hil.json")
    assert result.returncode == 1
    assert "hil: FAILED checks: armed" in result.stderr
    report = json.loads((tmp_path / "hil.json").read_text())
    assert report["vehicle"]["guard"] is None  # no NAVR_TRIPS heard: no guard runs there
    assert "navrun's guard script is not running on it" in report["vehicle"]["refusal"]


def test_navrun_does_not_arm_a_rover_without_the_guard(rover_without_guard, tmp_path):
    report_path = tmp_path / "run.json"
    run = drive(rover_without_guard.url, report_path, duration=5)
    _, stderr = run.communicate(timeout=60)
    assert run.returncode == 0, stderr
    report = json.loads(report_path.read_text())
    assert report["supervisor"]["transitions"] == [] and report["actions"]["ARM"] == 0
    assert stderr.count("navrun does not arm this vehicle: navrun's guard script is not running") == 1


def test_hil_refuses_line_faults_on_a_mavlink_port(tmp_path):
    result = hil("mavlink:tcp:127.0.0.1:5760", tmp_path / "hil.json", "--fault", "drop=0.01")
    assert result.returncode == 2
    assert "with a MAVLink port, hil runs its own silence trial" in result.stderr


def check(url: str) -> subprocess.CompletedProcess[str]:
    return navrun("check", "--profile", "scooter", "--camera", "synthetic://", "--port", url)


def test_check_finds_the_guard_and_its_parameters(rover):
    result = check(rover.url)
    assert result.returncode == 0, result.stdout
    assert f"ok  port: {rover.url}: rover answers, state DISARMED; the guard runs" in result.stdout


def test_check_names_what_a_rover_without_the_guard_lacks(rover_without_guard):
    result = check(rover_without_guard.url)
    assert result.returncode == 2
    line = next(line for line in result.stdout.splitlines() if line.startswith("FAIL port"))
    assert "SCR_ENABLE is 0, navrun needs 1" in line
    assert "NAVR_SYSID not found; the guard script has not run" in line
    assert "no word from navrun's guard script" in line


def test_a_vehicle_that_refuses_to_arm_is_not_driven_and_says_why(rover_not_ready, tmp_path):
    report_path = tmp_path / "run.json"
    run = drive(rover_not_ready.url, report_path, duration=4)
    _, stderr = run.communicate(timeout=60)
    assert run.returncode == 0, stderr
    report = json.loads(report_path.read_text())
    assert report["supervisor"]["transitions"] == []  # never armed
    assert report["vehicle"]["armed"] is False
    # The autopilot's own reason, from its STATUSTEXT; each reason said once, not once per attempt.
    refusals = [line for line in stderr.splitlines() if "the vehicle refused to arm (MAV_RESULT_FAILED): Arm: " in line]
    assert refusals and len(refusals) == len(set(refusals))
    assert report["vehicle"]["refusal"].startswith("the vehicle refused to arm (MAV_RESULT_FAILED): Arm: ")


def test_a_vehicle_that_refuses_guided_is_not_driven_and_says_why(rover, ground_station, tmp_path):
    # The vehicle's own setting that refuses GUIDED from a ground station (FLTMODE_GCSBLOCK, bit 10).
    ground_station.set_param("FLTMODE_GCSBLOCK", 1 << 10)
    report_path = tmp_path / "run.json"
    run = drive(rover.url, report_path, duration=4)
    _, stderr = run.communicate(timeout=60)
    assert run.returncode == 0, stderr
    report = json.loads(report_path.read_text())
    assert report["supervisor"]["transitions"] == []
    assert report["vehicle"]["mode"] == "MANUAL" and report["vehicle"]["armed"] is False
    assert report["link"]["counters"]["arm_requests"] == 0  # never asked to arm outside GUIDED
    assert report["link"]["counters"]["mode_refusals"] >= 2
    # The autopilot's reason, joined from the two STATUSTEXT chunks it comes in, and said once.
    why = (
        "the vehicle refused GUIDED (MAV_RESULT_FAILED): "
        "Mode change to GUID denied, GCS entry disabled (FLTMODE_GCSBLOCK)"
    )
    said = [line for line in stderr.splitlines() if "refused GUIDED" in line]
    assert len(said) == 1 and said[0].endswith(why), said
    assert report["vehicle"]["refusal"] == why


def test_an_autopilot_that_is_not_a_rover_is_refused_in_one_line(tmp_path):
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen()

        def copter() -> None:  # an ArduCopter's HEARTBEAT, once a tenth of a second
            connection, _ = server.accept()
            encoder = mavlink.MAVLink(None, 1, 1)
            heartbeat = encoder.heartbeat_encode(
                mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 3
            )
            with connection:
                for _ in range(100):
                    try:
                        connection.sendall(heartbeat.pack(encoder))
                    except OSError:
                        return
                    time.sleep(0.1)

        threading.Thread(target=copter, daemon=True).start()
        url = f"mavlink:tcp:127.0.0.1:{server.getsockname()[1]}"
        result = navrun("--profile", "scooter", "--camera", "synthetic://", "--port", url, "--frames", "5")
    assert result.returncode == 1
    assert f"{url}: the autopilot (system 1) is a MAV_TYPE_QUADROTOR, not a ground rover" in result.stderr


def test_an_autopilot_that_reboots_mid_run_is_a_new_vehicle_armed_only_by_the_supervisors_rules(
    rover, ground_station, tmp_path
):
    report_path = tmp_path / "run.json"
    run = drive(rover.url, report_path, duration=14)
    assert ground_station.wait_for(lambda: driving(ground_station), timeout=15)
    # Reboot the autopilot; armed, it reboots only when forced (param6, ArduPilot's magic number).
    ground_station.command(246, 1, 0, 0, 0, 0, 20190226)
    ground_station.pump(0.5)  # until the vehicle has acted on it
    ground_station.close()  # its connection ends with the old firmware
    _, stderr = run.communicate(timeout=60)
    assert run.returncode == 0, stderr
    report = json.loads(report_path.read_text())
    assert report["link"]["reconnects"] >= 1
    assert report["link"]["counters"]["controller_resets"] == 1
    assert "the autopilot rebooted" in stderr
    transitions = [state for state, _ in report["supervisor"]["transitions"]]
    assert transitions[:2] == ["ARMED", "DEGRADED"]  # the link went down under it: navrun's own stop
    # After the reboot the rover is a new one, disarmed (POWER_ON): navrun arms it again after its
    # healthy ticks, unless the RC transmitter's mode switch, read as the new firmware starts, has
    # put it in another mode first, which navrun then leaves alone.
    if "OVERRIDDEN" in report["supervisor"]["stopped_because"]:
        assert report["vehicle"]["mode"] != "GUIDED"
    else:
        assert "STARTING" in transitions and transitions.count("ARMED") == 2


def test_an_autopilot_killed_mid_run_is_a_lost_link_and_a_clean_stop(rover, ground_station, tmp_path):
    report_path = tmp_path / "run.json"
    run = drive(rover.url, report_path, duration=6)
    assert ground_station.wait_for(lambda: driving(ground_station), timeout=15)
    ground_station.close()
    rover.kill()  # SIGKILL: the autopilot is gone, as on a power cut
    _, stderr = run.communicate(timeout=60)
    assert run.returncode == 0, stderr
    report = json.loads(report_path.read_text())
    assert report["link"]["counters"]["disconnects"] == 1 and report["link"]["reconnects"] == 0
    assert report["link"]["counters"]["open_failures"] >= 1  # retried on its backoff, refused each time
    assert [state for state, _ in report["supervisor"]["transitions"]][:3] == ["ARMED", "DEGRADED", "FAILSAFE"]
    assert "link unhealthy" in report["supervisor"]["transitions"][1][1]


def test_the_simulated_world_renders_where_the_autopilot_drives(rover, tmp_path):
    """ArduPilot's own steering and speed controllers in the loop: the world places the camera at
    the pose the vehicle reports, in real time."""
    report_path = tmp_path / "run.json"
    command = ["--profile", "spherical", "--sim", "--port", rover.url, "--duration", "8", "--quiet"]
    result = navrun(*command, "--report", str(report_path), timeout=120)
    assert result.returncode == 0, result.stderr
    report = json.loads(report_path.read_text())
    sim = report["sim"]
    assert sim["vehicle"] == "mavlink" and not sim["lockstep"]
    assert sim["distance_m"] > 2.0 and sim["collisions"] == 0  # it drove the course, as the vehicle reported
    assert report["actions"]["DRIVE"] > 100 and report["vehicle"]["mode"] == "LOITER"


@pytest.mark.parametrize(
    ("extra", "says"),
    [
        (["--port", "mavlink:tcp:127.0.0.1:9", "--lockstep"], "the autopilot keeps its own clock; drop --lockstep"),
        (["--port", "mavlink:udpin:0.0.0.0:14550"], "the world reads the vehicle's pose on SITL's second TCP port"),
    ],
)
def test_a_world_that_cannot_follow_an_autopilot_is_refused_in_one_line(extra, says):
    result = navrun("--profile", "spherical", "--sim", *extra, "--frames", "5")
    assert result.returncode == 2
    assert says in result.stderr.strip().splitlines()[-1]
