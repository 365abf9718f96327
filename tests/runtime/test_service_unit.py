"""`navrun service`: the units it writes pass systemd's own checker, and the files install as documented."""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from profiles import load_profile
from runtime.service.unit import EVENT_FILE, device_unit, udev_rule

NAVRUN = str(Path(sys.executable).with_name("navrun"))
ANALYZE = shutil.which("systemd-analyze")
needs_analyze = pytest.mark.skipif(ANALYZE is None, reason="systemd-analyze is not installed")


def navrun(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([NAVRUN, *args], capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)


def verify(unit: Path) -> subprocess.CompletedProcess:
    """Plain verify exits 0 on parse warnings too, so both its status and its output count."""
    return subprocess.run(
        [ANALYZE, "verify", "--recursive-errors=yes", unit.name], capture_output=True, text=True, cwd=unit.parent
    )


@needs_analyze
@pytest.mark.parametrize("profile", ["event", "goal", "maze", "scooter", "spherical"])
def test_the_unit_of_each_profile_passes_systemd_analyze_verify_silently(tmp_path, profile):
    result = navrun("service", "unit", "--profile", profile)
    assert result.returncode == 0, result.stderr
    unit = tmp_path / f"navrun-{profile}.service"
    unit.write_text(result.stdout)
    checked = verify(unit)
    assert (checked.returncode, checked.stdout, checked.stderr) == (0, "", "")
    lines = set(result.stdout.splitlines())
    for expected in (
        "Type=notify",
        "WatchdogSec=2s",
        "Restart=on-failure",
        "KillMode=mixed",
        "SupplementaryGroups=dialout video",
        f"LimitRTPRIO={load_profile(profile).realtime.sched_fifo_priority}",
        "NoNewPrivileges=yes",
        "ProtectSystem=strict",
        "ProtectHome=yes",
        "PrivateTmp=yes",
        "DevicePolicy=closed",
        "DeviceAllow=/dev/motorctl rw",
        "StateDirectory=navrun",
        "LogsDirectory=navrun",
        "CacheDirectory=navrun",
        "After=dev-motorctl.device",
    ):
        assert expected in lines, expected
    assert any(line.startswith("CPUAffinity=") for line in lines)
    assert f"--profile {profile} " in result.stdout


def exposure(unit: Path) -> float:
    """The overall exposure `systemd-analyze security` gives a unit file, 0 (safe) to 10."""
    result = subprocess.run(
        [ANALYZE, "security", "--offline=yes", "--no-pager", unit.name], capture_output=True, text=True, cwd=unit.parent
    )
    found = re.search(r"Overall exposure level for \S+: ([0-9.]+) ", result.stdout)
    assert found, result.stdout + result.stderr
    return float(found[1])


@needs_analyze
@pytest.mark.parametrize(
    "args",
    [
        ("--profile", "scooter"),
        ("--profile", "spherical", "--port", "sim://"),
        ("--profile", "maze", "--port", "socket://192.168.1.20:7000"),  # a port over IP keeps the network
        ("--profile", "goal", "--camera", "rtsp://10.0.0.5/stream"),
    ],
)
def test_the_unit_is_hardened_to_at_most_3_0_exposed(tmp_path, args):
    result = navrun("service", "unit", *args)
    assert result.returncode == 0, result.stderr
    unit = tmp_path / "navrun-x.service"
    unit.write_text(result.stdout)
    assert verify(unit).stderr == ""
    assert exposure(unit) <= 3.0
    lines = result.stdout.splitlines()
    network = "socket://" in " ".join(args) or "rtsp://" in " ".join(args)
    assert ("PrivateNetwork=yes" in lines) is not network
    assert ("RestrictAddressFamilies=AF_UNIX AF_INET AF_INET6" in lines) is network


@needs_analyze
def test_the_installed_template_is_hardened_too(tmp_path):
    assert navrun("service", "install", "--prefix", str(tmp_path)).returncode == 0
    template = tmp_path / "etc/systemd/system/navrun@.service"
    instance = template.with_name("navrun@scooter.service")
    instance.write_text(template.read_text())
    assert exposure(instance) <= 3.0
    assert {"DeviceAllow=/dev/motorctl rw", "DeviceAllow=/dev/video0 rw"} <= set(template.read_text().splitlines())


@pytest.mark.parametrize(
    ("camera", "allowed"),
    [
        ("0", {"DeviceAllow=/dev/video0 rw"}),
        ("gst:v4l2src device=/dev/video2 ! videoconvert ! appsink", {"DeviceAllow=/dev/video2 rw"}),
        ("realsense://", {"DeviceAllow=char-video4linux rw", "DeviceAllow=char-usb_device rw"}),
        ("synthetic://", set()),
    ],
)
def test_the_unit_allows_exactly_the_camera_it_opens(camera, allowed):
    result = navrun("service", "unit", "--profile", "scooter", "--camera", camera)
    assert result.returncode == 0, result.stderr
    rules = {line for line in result.stdout.splitlines() if line.startswith("DeviceAllow=")}
    assert rules == {"DeviceAllow=/dev/motorctl rw", *allowed}


def test_a_port_that_is_a_url_gets_no_device_dependency():
    result = navrun("service", "unit", "--profile", "spherical", "--port", "sim://")
    assert result.returncode == 0, result.stderr
    assert ".device" not in result.stdout  # was Wants=sim:.device, which waits for nothing
    lines = result.stdout.splitlines()
    assert "DeviceAllow=/dev/ptmx rw" in lines and "DeviceAllow=char-pts rw" in lines  # the simulator's pty


@needs_analyze
def test_the_check_fails_on_a_unit_systemd_would_not_take(tmp_path):
    result = navrun("service", "unit", "--profile", "scooter")
    unit = tmp_path / "broken.service"
    unit.write_text(result.stdout.replace("KillMode=mixed", "KillMode=gently\nWatchdogSecs=2"))
    checked = verify(unit)
    assert "kill mode" in checked.stderr and "WatchdogSecs" in checked.stderr


@needs_analyze
def test_a_given_user_and_port_reach_the_unit(tmp_path):
    result = navrun("service", "unit", "--profile", "scooter", "--user", "robot", "--port", "/dev/ttyACM0")
    lines = result.stdout.splitlines()
    assert "User=robot" in lines and "After=dev-ttyACM0.device" in lines and "DeviceAllow=/dev/ttyACM0 rw" in lines
    assert "--port /dev/ttyACM0" in result.stdout
    unit = tmp_path / "navrun-scooter.service"
    unit.write_text(result.stdout)
    assert verify(unit).stderr == ""


@needs_analyze
def test_install_writes_the_template_the_udev_rule_and_the_robot_config(tmp_path):
    result = navrun("service", "install", "--prefix", str(tmp_path), "--usb-id", "0403:6001")
    assert result.returncode == 0, result.stderr
    template = tmp_path / "etc/systemd/system/navrun@.service"
    assert "--profile %i " in template.read_text()
    for profile in ("event", "goal", "maze", "scooter", "spherical"):
        checked = verify(template.with_name(f"navrun@{profile}.service"))  # the instance, from the template
        assert (checked.returncode, checked.stderr) == (0, "")
        config = tmp_path / f"etc/navrun/{profile}.toml"
        loaded = load_profile(profile, [config])  # the installed config is a valid profile layer
        camera = EVENT_FILE if profile == "event" else "/dev/video0"  # an event camera reads event files
        assert loaded.link.url == "/dev/motorctl" and loaded.camera.uri == camera
    rule = (tmp_path / "etc/udev/rules.d/70-navrun-motorctl.rules").read_text()
    active = [line for line in rule.splitlines() if line and not line.startswith("#")]
    assert active == [
        'SUBSYSTEM=="tty", ATTRS{idVendor}=="0403", ATTRS{idProduct}=="6001", '
        'SYMLINK+="motorctl", GROUP="dialout", MODE="0660", TAG+="systemd"'
    ]


def test_install_keeps_the_robots_own_config(tmp_path):
    config = tmp_path / "etc/navrun/scooter.toml"
    config.parent.mkdir(parents=True)
    config.write_text('[link]\nurl = "/dev/ttyTHS1"\n')
    result = navrun("service", "install", "--prefix", str(tmp_path))
    assert result.returncode == 0, result.stderr
    assert config.read_text() == '[link]\nurl = "/dev/ttyTHS1"\n' and f"kept {config}" in result.stderr
    assert "--usb-id" in result.stderr  # the rule is a template until the ids are given


def test_without_usb_ids_the_rule_is_a_commented_template():
    assert all(line.startswith("#") for line in udev_rule(None).splitlines())


def test_a_bad_usb_id_is_one_line_and_exit_2(tmp_path):
    result = navrun("service", "install", "--prefix", str(tmp_path), "--usb-id", "FTDI")
    assert result.returncode == 2 and "VENDOR:PRODUCT" in result.stderr
    assert not (tmp_path / "etc").exists()


@pytest.mark.skipif(shutil.which("systemd-escape") is None, reason="systemd-escape is not installed")
@pytest.mark.parametrize("path", ["/dev/motorctl", "/dev/serial/by-id/usb-FTDI_FT232R-if00-port0", "/dev/tty.x"])
def test_device_units_are_named_as_systemd_names_them(path):
    escaped = subprocess.run(["systemd-escape", "--path", path], capture_output=True, text=True, check=True)
    assert device_unit(path) == escaped.stdout.strip() + ".device"
