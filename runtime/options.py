"""Command-line options shared by `navrun --profile`, `navrun teleop`, `navrun check` and `navrun bench`."""

import argparse
import tempfile
from pathlib import Path

from profiles import available_profiles
from runtime.drive import DriveOptions
from runtime.recording.schema import FRAME_CODECS
from runtime.sources.sim_world import WorldOptions
from runtime.web.live import DEFAULT_PORT


def add_profile_arguments(parser: argparse.ArgumentParser, required: bool) -> None:
    """The profile and its layers: the profile, /etc/navrun/<name>.toml, each --config, each --set
    (later wins); --camera, --port and --model are shorthands applied last."""
    bundled = ", ".join(available_profiles())
    parser.add_argument("--profile", required=required, help=f"platform profile: a bundled name ({bundled}) or a .toml")
    parser.add_argument("--config", type=Path, action="append", default=[], help="TOML overriding the profile")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override one key")
    parser.add_argument("--camera", help="camera URI (synthetic://, /dev/video0, 0, a file, a folder, gst:...)")
    parser.add_argument("--port", help="controller port URL (sim://, /dev/ttyUSB0, socket://host:port)")
    parser.add_argument("--model", help="ONNX model, instead of the profile's; of a pipeline, NAME=FILE replaces one")


def add_record_arguments(parser: argparse.ArgumentParser) -> None:
    """--record, for `navrun --profile` and `navrun bench` (docs/record.md)."""
    parser.add_argument("--record", type=Path, metavar="FILE.mcap", help="record every tick in an MCAP log")
    parser.add_argument(
        "--record-codec",
        choices=FRAME_CODECS,
        default="png",
        help="colour frames: png (lossless: replay is exact, the default) or jpeg (smaller)",
    )


def add_drive_arguments(parser: argparse.ArgumentParser, required: bool) -> None:
    """Everything a run takes: `navrun --profile P` and `navrun teleop`."""
    add_profile_arguments(parser, required=required)
    parser.add_argument("--frames", type=int, help="stop after this many ticks")
    parser.add_argument("--duration", type=float, help="stop after this many seconds")
    parser.add_argument("--report", type=Path, help="write the JSON run report here")
    parser.add_argument("--quiet", action="store_true", help="no live status line")
    parser.add_argument("--loop", action="store_true", help="play a video file or image folder round and round")
    add_record_arguments(parser)
    parser.add_argument(
        "--web",
        metavar="[HOST:]PORT",
        help="serve the page that shows what the robot sees, and stops it (localhost unless HOST; docs/own-robot.md)",
    )
    parser.add_argument(
        "--live",
        nargs="?",
        const=str(DEFAULT_PORT),
        metavar="[HOST:]PORT",
        help=f"publish the recording's channels live to Foxglove (default port {DEFAULT_PORT}; localhost unless HOST)",
    )
    world = parser.add_argument_group("simulated world (the default of the bundled profiles; docs/sim.md)")
    world.add_argument("--sim", action="store_true", help="drive the simulated world: --camera sim:// --port sim://")
    world.add_argument("--sim-seed", type=int, help="course seed (default 0)")
    world.add_argument("--sim-style", help="default, varied, alt, or a style file (.toml) (default: default)")
    world.add_argument("--sim-length", type=float, help="course length in metres (default: the world's own)")
    world.add_argument(
        "--sim-map",
        type=Path,
        help="write the course's map, with the path driven, here (default: beside --report as .png, else in the "
        "system's temporary folder)",
    )
    world.add_argument(
        "--lockstep",
        action=argparse.BooleanOptionalAction,
        help="the world skips idle time and runs as fast as it can (default: the profile's world.lockstep)",
    )


def course_map_path(report: Path | None, profile: str, seed: int) -> Path:
    """A simulated run's map: beside its report, else where it litters no working folder."""
    if report is not None:
        return report.with_suffix(".png")
    return Path(tempfile.gettempdir()) / f"navrun-{Path(profile).stem}-seed{seed}.png"


def drive_options(args: argparse.Namespace) -> DriveOptions:
    """The run add_drive_arguments' options ask for; ValueError for a value out of range."""
    for name, value in (("--frames", args.frames), ("--duration", args.duration), ("--sim-length", args.sim_length)):
        if value is not None and value <= 0:
            raise ValueError(f"{name} must be positive, got {value}")
    world_flags = (
        ("--sim-seed", args.sim_seed),
        ("--sim-style", args.sim_style),
        ("--sim-length", args.sim_length),
        ("--sim-map", args.sim_map),
        ("--lockstep/--no-lockstep", args.lockstep),
    )
    return DriveOptions(
        profile=args.profile,
        configs=args.config,
        sets=args.set,
        camera=args.camera,
        port=args.port,
        model=args.model,
        frames=args.frames,
        duration_s=args.duration,
        report=args.report,
        quiet=args.quiet,
        loop=args.loop,
        sim=args.sim,
        world=WorldOptions(
            args.sim_seed or 0,
            args.sim_style or "default",
            args.lockstep,
            args.sim_length,
            map_path=args.sim_map or course_map_path(args.report, args.profile, args.sim_seed or 0),
        ),
        world_flags=tuple(flag for flag, value in world_flags if value is not None),
        record=args.record,
        record_codec=args.record_codec,
        web=args.web,
        live=args.live,
    )
