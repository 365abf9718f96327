"""Command-line options shared by `navrun --profile`, `navrun check` and `navrun bench`."""

import argparse
from pathlib import Path

from profiles import available_profiles
from runtime.recording.schema import FRAME_CODECS


def add_profile_arguments(parser: argparse.ArgumentParser, required: bool) -> None:
    """The profile and its layers: the profile, /etc/navrun/<name>.toml, each --config, each --set
    (later wins); --camera, --port and --model are shorthands applied last."""
    bundled = ", ".join(available_profiles())
    parser.add_argument("--profile", required=required, help=f"platform profile: a bundled name ({bundled}) or a .toml")
    parser.add_argument("--config", type=Path, action="append", default=[], help="TOML overriding the profile")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override one key")
    parser.add_argument("--camera", help="camera URI (synthetic://, /dev/video0, 0, a file, a folder, gst:...)")
    parser.add_argument("--port", help="controller port URL (sim://, /dev/ttyUSB0, socket://host:port)")
    parser.add_argument("--model", help="ONNX model, instead of the profile's")


def add_record_arguments(parser: argparse.ArgumentParser) -> None:
    """--record, for `navrun --profile` and `navrun bench` (docs/record.md)."""
    parser.add_argument("--record", type=Path, metavar="FILE.mcap", help="record every tick in an MCAP log")
    parser.add_argument(
        "--record-codec",
        choices=FRAME_CODECS,
        default="png",
        help="colour frames: png (lossless: replay is exact, the default) or jpeg (smaller)",
    )
