"""The world process on its own: the robot moves only by what its controller does with commands."""

import json
import sys
import time

import cv2
import numpy as np
import pytest

from firmware_bridge.link import DriveCommand, LinkConfig, MotorLink
from firmware_bridge.protocol import ControllerState
from firmware_bridge.simulator.process import GOAL_IMAGE, SimulatorProcess
from profiles import load_profile
from runtime.capture.event_format import EVENT_DTYPE, event_array_error
from runtime.capture.frame_channel import FrameChannel
from runtime.capture.world_camera import WorldCamera
from sim.scene import scene_for
from sim.style import load_style

from ..event_profile import write_event_profile

PROFILE = load_profile("scooter")


@pytest.fixture
def world(tmp_path):
    command = [sys.executable, "-m", "sim", "--profile", "scooter", "--dir", str(tmp_path),
               "--seed", "4", "--length", "30"]  # fmt: skip
    process = SimulatorProcess(command, tmp_path)
    pty = process.start()
    channel = FrameChannel(tmp_path / "frames")
    yield pty, channel, process
    process.stop()
    channel.close()


def _summary(tmp_path, process) -> dict:
    process.stop()
    return json.loads((tmp_path / "summary.json").read_text())


def test_without_commands_the_robot_stays_where_it_started(tmp_path, world):
    _, channel, process = world
    time.sleep(1.0)
    assert channel.newest(-1) is not None  # it renders all the same
    summary = _summary(tmp_path, process)
    assert summary["distance_m"] == 0.0 and summary["result"] == "running"


def test_armed_and_driven_straight_it_moves_at_the_commanded_speed(tmp_path, world):
    pty, channel, process = world
    with MotorLink(LinkConfig.from_profile(PROFILE, pty), clock=channel.now_ns) as link:
        link.wait_for_controller(3.0)
        link.arm()
        deadline = time.monotonic() + 3.0
        while link.controller_state is not ControllerState.ARMED and time.monotonic() < deadline:
            link.send(DriveCommand(0.0, 0.0, 200))  # arming completes on commands that hold still
            link.poll()
            time.sleep(0.01)
        assert link.controller_state is ControllerState.ARMED
        began = channel.now_ns()
        while channel.now_ns() - began < 2_000_000_000:
            link.send(DriveCommand(0.0, 1.0, 200))
            link.poll()
            time.sleep(1 / 16)
        link.safe_stop()
    summary = _summary(tmp_path, process)
    # 2 s at 1 m/s after 1 s of accelerating at 1 m/s^2 is 1.5 m; braking adds up to 0.25 m.
    assert 1.2 < summary["distance_m"] < 2.0
    assert summary["mean_abs_heading_error_deg"] < 2.0  # straight along the corridor


def test_a_room_world_writes_its_target_view_before_it_comes_up(tmp_path):
    command = [sys.executable, "-m", "sim", "--profile", "goal", "--dir", str(tmp_path), "--seed", "3"]
    process = SimulatorProcess(command, tmp_path)
    process.start()
    try:
        goal = cv2.imread(str(tmp_path / GOAL_IMAGE))
        channel = FrameChannel(tmp_path / "frames")
        deadline, first = time.monotonic() + 5.0, None
        while first is None and time.monotonic() < deadline:  # its first frame follows the pty
            first = channel.newest(-1)
            time.sleep(0.01)
        channel.close()
    finally:
        process.stop()
    scene = scene_for(load_profile("goal"), 3, load_style("default"))
    assert np.array_equal(goal, scene.render_goal())  # the goal pose's view, lossless
    assert first is not None and not np.array_equal(first[0], goal)  # the robot starts elsewhere


def test_an_event_camera_world_publishes_the_events_before_each_frame_and_they_bin_into_grids(tmp_path):
    profile = load_profile(str(write_event_profile(tmp_path)))
    command = [sys.executable, "-m", "sim", "--profile", profile.source, "--dir", str(tmp_path),
               "--seed", "2"]  # fmt: skip
    process = SimulatorProcess(command, tmp_path)
    pty = process.start()
    channel = FrameChannel(tmp_path / "frames")
    try:
        with MotorLink(LinkConfig.from_profile(profile, pty), clock=channel.now_ns) as link:
            link.wait_for_controller(3.0)
            link.arm()
            deadline = time.monotonic() + 3.0
            while link.controller_state is not ControllerState.ARMED and time.monotonic() < deadline:
                link.send(DriveCommand(0.0, 0.0, 150))
                link.poll()
                time.sleep(0.01)
            assert link.controller_state is ControllerState.ARMED
            camera = WorldCamera(channel, lambda: process.alive, profile.camera)
            seen = []
            while len(seen) < 10 and time.monotonic() < deadline + 10:
                link.send(DriveCommand(45.0, 0.0, 150))  # turning on the spot
                link.poll()
                newest = channel.newest(seen[-1][2] if seen else -1)
                if newest is not None:
                    seen.append(newest)
                time.sleep(0.01)
            link.safe_stop()
            grid = camera.read_latest()
    finally:
        process.stop()
        channel.close()
    assert len(seen) == 10
    for events, t_frame, _ in seen:
        assert events.dtype == EVENT_DTYPE and event_array_error(events, 128, 96) == ""
        assert np.all(events["t"] < t_frame)
    assert max(len(events) for events, _, _ in seen[5:]) > 1000  # the walls sweep past as it turns
    assert grid is not None and grid.pixels.shape == (5, 96, 128) and grid.pixels.dtype == np.float32
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["dropped_events"] == 0  # a window's capacity is 8 events a pixel
