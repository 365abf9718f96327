"""The systemd unit that runs navrun on a robot, its udev rule and its /etc config (docs/deploy.md).

One template, `navrun@.service`, whose instance is the profile: `systemctl enable --now
navrun@scooter`. `navrun service unit --profile P` prints the same unit with the profile filled in.
"""

import os
import re
from dataclasses import dataclass
from pathlib import Path

MOTOR_LINK = "/dev/motorctl"  # the udev rule's stable name for the motor controller's serial port
STATE_DIR = "/var/lib/navrun"  # StateDirectory=navrun
# Serial and camera devices by their driver's major name (/proc/devices), so a replugged adapter
# that comes back as ttyUSB1 is still allowed: USB serial, CDC-ACM, the Jetson's UARTs, V4L2.
DEVICE_CLASSES = ("char-ttyUSB", "char-ttyACM", "char-ttyTHS", "char-video4linux")


@dataclass(frozen=True)
class UnitOptions:
    executable: Path  # navrun's console script, by absolute path
    profile: str = "%i"  # the template's instance
    user: str = "navrun"
    port: str | None = None  # None: the port of /etc/navrun/<profile>.toml (the udev link)
    cpus: str = ""  # CPUAffinity=; '' keeps CPU 0, which takes most interrupts, for the kernel
    rtprio: int = 50  # LimitRTPRIO=: the profiles' realtime.sched_fifo_priority
    watchdog_s: int = 2
    start_timeout_s: int = 300  # a first TensorRT engine build takes minutes


def default_cpus(count: int | None = None) -> str:
    """Every CPU but 0; all of them on a single core."""
    if count is None:
        count = os.cpu_count() or 1
    return "0" if count < 2 else "1" if count == 2 else f"1-{count - 1}"


def device_unit(path: str) -> str:
    """The .device unit systemd makes for a /dev path tagged "systemd", named as by systemd-escape --path."""
    escaped = "".join(c if re.fullmatch(r"[A-Za-z0-9:_./]", c) else f"\\x{ord(c):02x}" for c in path.strip("/"))
    if escaped.startswith("."):
        escaped = "\\x2e" + escaped[1:]
    return escaped.replace("/", "-") + ".device"


def unit_text(o: UnitOptions) -> str:
    port = o.port or MOTOR_LINK
    exec_start = f"{o.executable} --profile {o.profile} --report {STATE_DIR}/{o.profile}-report.json"
    if o.port:
        exec_start += f" --port {o.port}"
    device_allow = [f"DeviceAllow={device} rw" for device in DEVICE_CLASSES]
    if port.startswith("/dev/"):
        device_allow.insert(0, f"DeviceAllow={port} rw")
    lines = [
        f"# navrun, profile {o.profile}: written by `navrun service` (docs/deploy.md)",
        "[Unit]",
        f"Description=navrun edge-inference loop, profile {o.profile}",
        # Start once the controller's port exists (the udev rule's TAG+="systemd" makes it a unit).
        f"Wants={device_unit(port)}",
        f"After={device_unit(port)}",
        "StartLimitIntervalSec=120",
        "StartLimitBurst=5",
        "",
        "[Service]",
        "Type=notify",
        "NotifyAccess=main",
        f"ExecStart={exec_start}",
        # Pinged from the control loop after whole ticks: a hung loop is restarted.
        f"WatchdogSec={o.watchdog_s}s",
        f"TimeoutStartSec={o.start_timeout_s}s",
        # SIGTERM goes to navrun alone: it commands the safe stop, writes the report, and stops
        # its own children (a simulated world), which would otherwise die before the safe stop.
        "KillMode=mixed",
        "TimeoutStopSec=10s",
        "Restart=on-failure",
        "RestartSec=2s",
        f"User={o.user}",
        f"Group={o.user}",
        "SupplementaryGroups=dialout video",
        f"LimitRTPRIO={o.rtprio}",
        f"CPUAffinity={o.cpus or default_cpus()}",
        "NoNewPrivileges=yes",
        "ProtectSystem=strict",
        "ProtectHome=yes",
        "PrivateTmp=yes",
        "DevicePolicy=closed",
        *device_allow,
        # Writable under ProtectSystem=strict: reports, logs, and TensorRT's engine cache
        # (model.trt_engine_cache, /var/cache/navrun/trt by default).
        "StateDirectory=navrun",
        "LogsDirectory=navrun",
        "CacheDirectory=navrun",
        "Environment=PYTHONUNBUFFERED=1",
        f"SyslogIdentifier=navrun-{o.profile}",
        "",
        "[Install]",
        "WantedBy=multi-user.target",
        "",
    ]
    return "\n".join(lines)


def udev_rule(usb_id: str | None) -> str:
    """The rule that names the controller's USB serial adapter /dev/motorctl; without a
    VENDOR:PRODUCT id, a commented template saying how to find it."""
    head = [
        "# The motor controller's serial port as /dev/motorctl, whatever ttyUSB/ttyACM number it gets;",
        '# TAG+="systemd" makes dev-motorctl.device, which navrun@.service waits for.',
        "# Find the ids with: udevadm info --attribute-walk --name=/dev/ttyUSB0 | grep -m2 -E 'idVendor|idProduct'",
    ]
    vendor, product = (usb_id or "VVVV:PPPP").split(":")
    rule = (
        f'SUBSYSTEM=="tty", ATTRS{{idVendor}}=="{vendor}", ATTRS{{idProduct}}=="{product}", '
        'SYMLINK+="motorctl", GROUP="dialout", MODE="0660", TAG+="systemd"'
    )
    return "\n".join([*head, rule if usb_id else f"# {rule}", ""])


EVENT_FILE = "/var/lib/navrun/events.npy"


def parse_usb_id(text: str) -> str:
    if not re.fullmatch(r"[0-9a-fA-F]{4}:[0-9a-fA-F]{4}", text):
        raise ValueError(f"--usb-id {text!r}: expected VENDOR:PRODUCT, four hex digits each, as lsusb prints")
    return text.lower()


def robot_config(profile: str, camera_format: str) -> str:
    """/etc/navrun/<profile>.toml as installed: the robot's own camera and port over the bundled
    profile, whose defaults are the simulated world (docs/profiles.md, layer 2)."""
    camera = (
        f'uri = "{EVENT_FILE}"  # events in the layout of docs/events.md: no live event camera driver yet'
        if camera_format == "events"
        else 'uri = "/dev/video0"  # a V4L2 node, gst:... for a CSI camera (docs/deploy.md), or a folder'
    )
    return "\n".join(
        [
            f"# The robot's settings over the bundled profile {profile!r}; read by every navrun --profile {profile}.",
            "# Any profile key may be set here (docs/profiles.md); --config and --set still win over it.",
            "[camera]",
            camera,
            "",
            "[link]",
            f"url = \"{MOTOR_LINK}\"  # the udev rule's name for the controller's port",
            "",
        ]
    )
