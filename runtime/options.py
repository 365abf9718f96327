"""Command-line options shared by `navrun --profile` and `navrun check`."""

import argparse
from pathlib import Path


def add_profile_arguments(parser: argparse.ArgumentParser, required: bool) -> None:
    """The profile and its layers: the profile, /etc/navrun/<name>.toml, each --config, each --set
    (later wins); --camera, --port and --model are shorthands applied last."""
    parser.add_argument(
        "--profile", required=required, help="platform profile: a bundled name (spherical, scooter) or a .toml"
    )
    parser.add_argument("--config", type=Path, action="append", default=[], help="TOML overriding the profile")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override one key")
    parser.add_argument("--camera", help="camera URI (synthetic://, /dev/video0, 0, a file, a folder, gst:...)")
    parser.add_argument("--port", help="controller port URL (sim://, /dev/ttyUSB0, socket://host:port)")
    parser.add_argument("--model", help="ONNX model, instead of the profile's")
