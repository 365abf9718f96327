"""`navrun bench-render` runs from the console script and prints its numbers (it asserts no speed)."""

import subprocess
import sys
from pathlib import Path

NAVRUN = str(Path(sys.executable).with_name("navrun"))


def test_bench_render_prints_the_cost_per_frame():
    result = subprocess.run([NAVRUN, "bench-render", "--frames", "3"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    depth, fisheye, maze, room, events = result.stdout.splitlines()
    assert depth.startswith("depth 640x480: p50 ") and depth.endswith("per frame (budget 5 ms)")
    # The spherical, maze and goal profiles' camera modes.
    assert fisheye.startswith("fisheye 202x202: p50 ") and fisheye.endswith("per frame (budget 5 ms)")
    assert maze.startswith("maze 128x96: p50 ") and maze.endswith("per frame (budget 5 ms)")
    assert room.startswith("room 298x224: p50 ") and room.endswith("per frame (budget 5 ms)")
    assert events.startswith("event sensor 128x96: p50 ") and events.endswith("its events every 10 ms")


def test_bench_render_refuses_a_bad_frame_count_in_one_line():
    result = subprocess.run([NAVRUN, "bench-render", "--frames", "0"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert result.stderr.strip() == "navrun bench-render: --frames must be at least 1, got 0"
