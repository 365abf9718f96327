"""`navrun teleop`: drive the robot by hand through the same loop, supervisor, TTLs and safe stops as
the network drives it (docs/own-robot.md)."""

import argparse
from dataclasses import replace

from runtime.drive import drive
from runtime.options import add_drive_arguments, drive_options
from runtime.teleop.hand import HandOptions

HELP = "drive by hand from a gamepad or the web page, holding a dead man's switch; record drives for a dataset"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_drive_arguments(parser, required=True)
    parser.add_argument(
        "--gamepad",
        metavar="DEVICE",
        help="a pad: /dev/input/eventN, auto (the first gamepad), or replay:FILE.jsonl (a recorded one)",
    )
    parser.add_argument(
        "--sim-operator",
        action="store_true",
        help="the simulated world's expert drives, through the page (--sim --web): tests and training drives",
    )


def run(args: argparse.Namespace) -> int:
    if args.gamepad is None and args.web is None:
        raise ValueError("navrun teleop needs an input to drive by: --web PORT (the page), or --gamepad auto")
    if args.lockstep:
        raise ValueError("--lockstep: a person drives in real time, so the world does too; drop it")
    options = drive_options(args)
    # The world keeps real time whatever the profile's world.lockstep says.
    real_time = replace(options.world, lockstep=False)
    hand = HandOptions(gamepad=args.gamepad, scripted_operator=args.sim_operator)
    return drive(replace(options, world=real_time, hand=hand))
