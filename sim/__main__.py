"""`python -m sim`: the world process that `navrun --sim` starts.

It prints 'PTY <path>' once its controller's pty and its frame channel (DIR/frames) exist (with
--vehicle, an autopilot's pose in place of the controller: 'PTY <the --port navrun drives it on>'), and,
in a world with a goal, DIR/goal.png, the target view; it runs until SIGTERM, and then writes
DIR/summary.json (the run's result and driven path), DIR/course.png (its map) and
DIR/history.jsonl (the simulated controller's history).
"""

from firmware_bridge.child_process import outlive_unit_wide_signals

outlive_unit_wide_signals()  # before the slow imports: see firmware_bridge/child_process.py

import argparse
import signal
import sys
from pathlib import Path
from types import FrameType

import cv2

from firmware_bridge.faults import parse_fault_spec
from firmware_bridge.simulator.history import SimHistory
from firmware_bridge.simulator.process import COURSE_MAP, GOAL_IMAGE, HISTORY
from profiles import load_profile
from runtime.capture.frame_channel import FrameChannel, event_shape, shape_of
from sim.process import World
from sim.scene import scene_for
from sim.style import STYLE_CHOICES, load_style


def main() -> int:
    parser = argparse.ArgumentParser(prog="python -m sim", description=__doc__.splitlines()[0])
    parser.add_argument("--profile", required=True)
    parser.add_argument("--dir", type=Path, required=True, help="folder for tty, frames, summary.json, history.jsonl")
    parser.add_argument("--seed", type=int, default=0, help="course seed")
    parser.add_argument("--style", default="default", help=STYLE_CHOICES)
    parser.add_argument("--length", type=float, help="course length in metres (default: the world's own)")
    parser.add_argument(
        "--fault", default="", metavar="SPEC", help="faults on the controller's line (docs/protocol.md)"
    )
    parser.add_argument("--fault-seed", type=int, default=0, help="seed of the fault injection")
    parser.add_argument("--lockstep", action="store_true", help="skip ahead when navrun asks")
    parser.add_argument(
        "--vehicle",
        metavar="HOST:PORT",
        help="render where an autopilot reports itself (its MAVLink TCP port), not a simulated controller's plant",
    )
    parser.add_argument("--port", help="with --vehicle: the port navrun drives the vehicle on, said as the PTY line")
    parser.add_argument(
        "--operator", metavar="URL", help="the expert drives by hand through navrun's page at this ws:// URL"
    )
    parser.add_argument("--config", type=Path, action="append", default=[])
    parser.add_argument("--set", action="append", default=[])
    args = parser.parse_args()
    try:
        profile = load_profile(args.profile, args.config, args.set)
        style = load_style(args.style)
        scene = scene_for(profile, args.seed, style, args.length)
        faults = parse_fault_spec(args.fault)
    except ValueError as exc:
        print(f"navrun world: {exc}", file=sys.stderr)
        return 2
    sensor = scene.event_sensor
    shape = event_shape(sensor.capacity) if sensor else shape_of(scene.render(*scene.start))
    channel = FrameChannel(args.dir / "frames", create_with=shape)
    history = SimHistory.to_file(args.dir / HISTORY)
    vehicle = None
    if args.vehicle:
        from sim.vehicle_pose import VehiclePose

        host, _, port = args.vehicle.rpartition(":")
        vehicle = VehiclePose((host, int(port)), scene.start)
    world = World(
        profile, scene, style.name, channel, args.dir / "tty", args.lockstep, faults, args.fault_seed, history, vehicle
    )

    def on_signal(signum: int, frame: FrameType | None) -> None:
        world.stop()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    if scene.goal is not None:
        cv2.imwrite(str(args.dir / GOAL_IMAGE), scene.render_goal())
    if world.controller is not None:
        world.controller.start()
        print(f"PTY {world.controller.link_path}", flush=True)
    else:
        print(f"PTY {args.port}", flush=True)  # navrun's own link to the vehicle
    operator = None
    if args.operator:
        from sim.operator import ScriptedOperator

        operator = ScriptedOperator(profile, scene, world.body, args.operator, args.seed).start()
    try:
        world.run()
    finally:
        if operator is not None:
            operator.stop()
        world.save(args.dir / "summary.json", args.dir / COURSE_MAP)
        channel.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
