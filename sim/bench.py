"""`navrun bench-render`: milliseconds per rendered frame, at the profile's camera size.

numpy's element-wise work runs on one thread, so this is the cost on one core.
"""

import argparse
import time

import numpy as np

from sim.corridor import generate
from sim.depth_camera import DepthCameraModel, DepthRenderer

HELP = "time the simulated cameras' renderers (a benchmark: prints p50 and p99 per frame)"
BUDGET_MS = 5.0  # per frame on one core, so a world can render at the camera's rate beside navrun


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--frames", type=int, default=500, help="frames to render (default 500)")
    parser.add_argument("--seed", type=int, default=0, help="course seed")


def run(args: argparse.Namespace) -> int:
    if args.frames < 1:
        raise ValueError(f"--frames must be at least 1, got {args.frames}")
    corridor = generate(args.seed)
    model = DepthCameraModel()
    renderer = DepthRenderer(corridor.walls, model, seed=args.seed)
    x0, y0 = corridor.centreline[0]
    heading = corridor.start_heading_rad
    times = []
    for i in range(args.frames):
        along = 0.01 * i  # walk down the first straight, so each frame differs
        start = time.perf_counter_ns()
        renderer.render(x0 + along * np.cos(heading), y0 + along * np.sin(heading), heading)
        times.append(time.perf_counter_ns() - start)
    ms = np.array(times) / 1e6
    p50, p99 = np.percentile(ms, (50, 99))
    print(f"depth {model.width}x{model.height}: p50 {p50:.2f} ms, p99 {p99:.2f} ms per frame (budget {BUDGET_MS:g} ms)")
    return 0
