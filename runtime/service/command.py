"""`navrun service unit|install`: run navrun under systemd on the robot (docs/deploy.md).

navrun service unit --profile P [--user U] [--port DEV]   print the unit for one profile
navrun service install [--prefix DIR] [--usb-id VID:PID]  write the template unit, the udev
                                                          rule, /etc/navrun/<profile>.toml, and
                                                          what an ArduPilot Rover needs on board
"""

import argparse
import shutil
import sys
from pathlib import Path

from firmware_bridge.mavlink.vehicle_setup import GUARD_SCRIPT, PARAM_FILE, write_setup
from profiles import available_profiles, load_profile
from profiles.schema import Link
from runtime.onnxruntime_log import onnxruntime
from runtime.service.unit import UnitOptions, parse_usb_id, robot_config, udev_rule, unit_text

HELP = "systemd: print the unit for a profile, or install the template unit, udev rule and /etc config"
TEMPLATE = Path("etc/systemd/system/navrun@.service")
UDEV_RULE = Path("etc/udev/rules.d/70-navrun-motorctl.rules")
CONFIG_DIR = Path("etc/navrun")
GPU_PROVIDERS = ("TensorrtExecutionProvider", "CUDAExecutionProvider")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    actions = parser.add_subparsers(dest="action", required=True, metavar="{unit,install}")
    unit = actions.add_parser("unit", help="print the unit that runs one profile")
    unit.add_argument("--profile", required=True, help="a bundled profile name, or a .toml")
    unit.add_argument("--user", default="navrun", help="the account it runs as (default navrun)")
    unit.add_argument("--port", help="the controller's port (default: the one in /etc/navrun/<profile>.toml)")
    unit.add_argument("--camera", help="the camera (default: the one in /etc/navrun/<profile>.toml)")
    install = actions.add_parser("install", help="write navrun@.service, the udev rule and /etc/navrun/*.toml")
    install.add_argument("--prefix", type=Path, default=Path("/"), help="root to install under (default /)")
    install.add_argument("--user", default="navrun", help="the account it runs as (default navrun)")
    install.add_argument("--usb-id", help="the controller's USB VENDOR:PRODUCT, for the udev rule")


def run(args: argparse.Namespace) -> int:
    executable = _executable()
    if args.action == "unit":
        profile = load_profile(args.profile)
        options = UnitOptions(
            executable,
            profile=profile.name,
            user=args.user,
            port=args.port,
            camera=args.camera,
            configured_camera=profile.camera.uri,
            gpu=_gpu_provider_installed(),
            cpus=",".join(map(str, profile.realtime.cpu_affinity)),
            rtprio=profile.realtime.sched_fifo_priority or UnitOptions.rtprio,
        )
        sys.stdout.write(unit_text(options))
        return 0
    prefix: Path = args.prefix
    usb_id = None if args.usb_id is None else parse_usb_id(args.usb_id)
    _write(prefix / TEMPLATE, unit_text(UnitOptions(executable, user=args.user, gpu=_gpu_provider_installed())))
    _write(prefix / UDEV_RULE, udev_rule(usb_id))
    for name in available_profiles():
        _write(
            prefix / CONFIG_DIR / f"{name}.toml", robot_config(name, load_profile(name).camera.frame_format), keep=True
        )
    # For a robot whose controller is an ArduPilot Rover (--port mavlink:...): what goes on the autopilot.
    ardupilot = prefix / CONFIG_DIR / "ardupilot"
    write_setup(ardupilot, Link().mavlink_system_id)
    if usb_id is None:
        print(f"edit {prefix / UDEV_RULE}, or rerun with --usb-id VENDOR:PRODUCT (lsusb shows it)", file=sys.stderr)
    print(
        f"an ArduPilot Rover: copy {ardupilot / GUARD_SCRIPT} to its APM/scripts/ and load "
        f"{ardupilot / PARAM_FILE} (docs/mavlink.md)",
        file=sys.stderr,
    )
    print(
        f"next: useradd --system --groups dialout,video {args.user}; udevadm control --reload; "
        "systemctl daemon-reload; systemctl enable --now navrun@<profile>",
        file=sys.stderr,
    )
    return 0


def _gpu_provider_installed() -> bool:
    """Whether this machine's ONNX Runtime has a GPU provider, which the unit's hardening allows for."""
    return any(p in onnxruntime().get_available_providers() for p in GPU_PROVIDERS)


def _executable() -> Path:
    """navrun's console script beside this interpreter (a venv's bin/), else the one on PATH."""
    beside = Path(sys.executable).with_name("navrun")
    found = beside if beside.is_file() else Path(shutil.which("navrun") or "")
    if not found.is_absolute():
        raise ValueError("cannot find the navrun executable for ExecStart=: install navrun, then run this again")
    if found.is_relative_to("/home") or found.is_relative_to("/root"):
        print(
            f"navrun service: warning: {found} is under a home folder, which the unit's ProtectHome=yes hides; "
            "install navrun in /opt (docs/deploy.md)",
            file=sys.stderr,
        )
    return found


def _write(path: Path, text: str, keep: bool = False) -> None:
    """keep: an existing file holds the robot's own settings, so it stays as it is."""
    if keep and path.exists():
        print(f"kept {path}", file=sys.stderr)
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    print(f"wrote {path}", file=sys.stderr)
