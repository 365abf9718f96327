"""The systemd unit that runs navrun on a robot, its udev rule and its /etc config (docs/deploy.md).

One template, `navrun@.service`, whose instance is the profile: `systemctl enable --now
navrun@scooter`. `navrun service unit --profile P` prints the same unit with the profile filled in.
"""

import os
import re
from dataclasses import dataclass
from pathlib import Path

from profiles.camera_format import CameraFormat

MOTOR_LINK = "/dev/motorctl"  # the udev rule's stable name for the motor controller's serial port
CAMERA = "/dev/video0"  # the camera of /etc/navrun/<profile>.toml as installed
STATE_DIR = "/var/lib/navrun"  # StateDirectory=navrun
# What a camera or port of these kinds opens on the network, so the unit lets it.
NETWORK_SCHEMES = ("rtsp://", "rtsps://", "http://", "https://", "udp://", "tcp://", "socket://", "rfc2217://")
NETWORK_ELEMENTS = ("rtspsrc", "udpsrc", "tcpclientsrc", "souphttpsrc", "srtsrc")  # gst: pipelines


@dataclass(frozen=True)
class UnitOptions:
    executable: Path  # navrun's console script, by absolute path
    profile: str = "%i"  # the template's instance
    user: str = "navrun"
    port: str | None = None  # None: the port of /etc/navrun/<profile>.toml (the udev link)
    camera: str | None = None  # None: the camera of /etc/navrun/<profile>.toml
    configured_camera: str = CAMERA  # that camera: the unit allows its device node, or the network
    cpus: str = ""  # CPUAffinity=; '' keeps CPU 0, which takes most interrupts, for the kernel
    rtprio: int = 50  # LimitRTPRIO=: the profiles' realtime.sched_fifo_priority
    watchdog_s: int = 2
    start_timeout_s: int = 300  # a first TensorRT engine build takes minutes
    gpu: bool = False  # a GPU execution provider is installed (CUDA, TensorRT)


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


def uses_network(camera: str, port: str) -> bool:
    """Whether the camera or the controller's port is reached over IP."""
    return (
        camera.startswith(NETWORK_SCHEMES)
        or port.startswith(NETWORK_SCHEMES)
        or (camera.startswith("gst:") and any(element in camera for element in NETWORK_ELEMENTS))
    )


def device_rules(camera: str, port: str) -> list[str]:
    """DeviceAllow= for exactly the devices the service opens, by the names it opens them by."""
    allowed = [f"DeviceAllow={port} rw"] if port.startswith("/dev/") else []
    if port.startswith("sim://"):  # the simulated controller's pseudo-terminal
        allowed += ["DeviceAllow=/dev/ptmx rw", "DeviceAllow=char-pts rw"]
    if camera.isdigit():  # OpenCV's camera index: the V4L2 node of that number
        camera = f"/dev/video{camera}"
    nodes = re.findall(r"device=(/dev/\S+)", camera) if camera.startswith("gst:") else [camera]
    allowed += [f"DeviceAllow={node} rw" for node in nodes if node.startswith("/dev/")]
    if camera.startswith("realsense://"):
        # librealsense opens the camera's several V4L2 nodes, or its USB device, by its own choice.
        allowed += ["DeviceAllow=char-video4linux rw", "DeviceAllow=char-usb_device rw"]
    return allowed


def exec_argument(value: str) -> str:
    """One argument of ExecStart=, as systemd splits and expands it: a gst: pipeline has spaces."""
    escaped = value.replace("%", "%%").replace("$", "$$")
    if not re.search(r"[\s\"'\\;]", escaped):
        return escaped
    return '"' + escaped.replace("\\", "\\\\").replace('"', '\\"') + '"'


def unit_text(o: UnitOptions) -> str:
    port = o.port or MOTOR_LINK
    exec_start = f"{o.executable} --profile {o.profile} --report {STATE_DIR}/{o.profile}-report.json"
    if o.port:
        exec_start += f" --port {exec_argument(o.port)}"
    if o.camera:
        exec_start += f" --camera {exec_argument(o.camera)}"
    camera = o.camera or o.configured_camera
    # Only a device path has a .device unit to wait for; a URL (sim://, socket://) has none.
    device = [f"Wants={device_unit(port)}", f"After={device_unit(port)}"] if port.startswith("/dev/") else []
    network = uses_network(camera, port)
    families = "AF_UNIX AF_INET AF_INET6" if network else "AF_UNIX"
    if camera.startswith("realsense://"):
        families += " AF_NETLINK"  # librealsense watches udev for the camera's hotplug
    lines = [
        f"# navrun, profile {o.profile}: written by `navrun service` (docs/deploy.md)",
        "[Unit]",
        f"Description=navrun edge-inference loop, profile {o.profile}",
        # Start once the controller's port exists (the udev rule's TAG+="systemd" makes it a unit).
        *device,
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
        # SCHED_FIFO up to this priority without any capability: RestrictRealtime= stays off.
        f"LimitRTPRIO={o.rtprio}",
        f"CPUAffinity={o.cpus or default_cpus()}",
        "",
        "# Hardening: `systemd-analyze security navrun@<profile>` scores what is left open.",
        "NoNewPrivileges=yes",
        "CapabilityBoundingSet=",
        "AmbientCapabilities=",
        "ProtectSystem=strict",
        "ProtectHome=yes",
        "PrivateTmp=yes",
        "PrivateMounts=yes",
        "PrivateUsers=yes",
        "ProtectKernelTunables=yes",
        "ProtectKernelModules=yes",
        "ProtectKernelLogs=yes",
        "ProtectControlGroups=yes",
        "ProtectClock=yes",
        "ProtectHostname=yes",
        "ProtectProc=invisible",
        # ProcSubset= stays all: ONNX Runtime reads /proc/cpuinfo to choose its kernels.
        "RestrictNamespaces=yes",
        "RestrictSUIDSGID=yes",
        "LockPersonality=yes",
        "RemoveIPC=yes",
        "UMask=0027",
        *(
            # Not tested here, where no GPU is: turn it on in a drop-in once the GPU's providers run under it.
            ["# MemoryDenyWriteExecute= stays off: a GPU execution provider is installed (docs/deploy.md)"]
            if o.gpu
            else ["MemoryDenyWriteExecute=yes"]  # ONNX Runtime's CPU kernels are compiled ahead, not JIT
        ),
        f"RestrictAddressFamilies={families}",  # AF_UNIX: the notify socket and the journal
        *(
            ["# The network stays open: the camera or the controller's port is reached over IP."]
            if network
            else ["PrivateNetwork=yes", "IPAddressDeny=any"]
        ),
        "SystemCallArchitectures=native",
        "SystemCallFilter=@system-service",
        "SystemCallFilter=~@privileged",
        "SystemCallErrorNumber=EPERM",  # a refused call fails with EPERM rather than killing the loop
        "DevicePolicy=closed",
        *device_rules(camera, port),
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


def robot_config(profile: str, camera: CameraFormat) -> str:
    """/etc/navrun/<profile>.toml as installed: the robot's own camera and port over the bundled
    profile, whose defaults are the simulated world (docs/profiles.md, layer 2)."""
    camera = (
        f'uri = "{EVENT_FILE}"  # events in the layout of docs/events.md: no live event camera driver yet'
        if camera.events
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
