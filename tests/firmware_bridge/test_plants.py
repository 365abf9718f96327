import math

import pytest

from firmware_bridge.simulator.plants import Holonomic, StepperHandlebar, Unicycle, plant_for
from profiles import load_profile
from sim.body import Body


@pytest.fixture
def scooter() -> StepperHandlebar:
    plant = plant_for(load_profile("scooter").plant)
    assert isinstance(plant, StepperHandlebar)
    return plant


def test_stepper_is_rate_limited_and_stays_within_travel(scooter):
    c = scooter.config
    scooter.step(5.0, 0.0, 0.1)
    assert scooter.steer_deg == pytest.approx(c.max_step_rate_hz * 0.1 / c.steps_per_deg)
    for _ in range(100):
        scooter.step(30.0, 0.0, 0.01)
    assert scooter.steer_deg == c.travel_deg


def test_stepper_lands_on_whole_steps(scooter):
    for _ in range(100):
        scooter.step(1.23456, 0.0, 0.01)
    assert scooter.steer_deg * scooter.config.steps_per_deg == pytest.approx(round(1.23456 * 400))


def test_speed_ramps_at_accel_and_brakes_at_decel(scooter):
    c = scooter.config
    scooter.step(0.0, 1.5, 0.5)
    assert scooter.speed_mps == pytest.approx(c.max_accel_mps2 * 0.5)
    scooter.step(0.0, 0.0, 0.1)
    assert scooter.speed_mps == pytest.approx(c.max_accel_mps2 * 0.5 - c.brake_decel_mps2 * 0.1)


def test_unicycle_turns_toward_the_heading_within_limits():
    plant = plant_for(load_profile("spherical").plant)
    assert isinstance(plant, Unicycle)
    c = plant.config
    plant.step(90.0, 0.5, 0.1)
    assert plant._yaw_rate == pytest.approx(c.max_yaw_accel_dps2 * 0.1)  # acceleration-limited
    for _ in range(200):
        plant.step(90.0, 0.5, 0.01)
    assert plant._yaw_rate == c.max_yaw_rate_dps  # rate-limited
    assert plant.yaw_deg > 0  # positive heading offset turns left (counter-clockwise)
    left, right = plant.encoder_counts
    assert right > left


def test_a_holonomic_base_strafes_and_turns_as_a_unicycle_does():
    plant = plant_for(load_profile("goal").plant)
    assert isinstance(plant, Holonomic) and plant.strafes
    for _ in range(100):
        plant.step(0.0, 0.0, 0.01, lateral_target_mps=0.25)
    assert plant.lateral_mps == pytest.approx(0.25)  # reached within 0.25 s at 1 m/s^2
    assert plant.speed_mps == 0.0 and plant.yaw_deg == 0.0
    assert not plant_for(load_profile("maze").plant).strafes


def test_a_body_moves_sideways_to_its_left():
    body = Body(plant_for(load_profile("goal").plant), 0.0, 0.0, math.pi / 2)  # facing north
    for _ in range(1000):
        body.step(0.0, 0.0, 0.001, 0.25)
    assert body.x < -0.1 and abs(body.y) < 1e-9  # its left is west
