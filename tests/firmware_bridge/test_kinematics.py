"""One steering model for the simulated plants and the MAVLink backend."""

import pytest

from firmware_bridge.kinematics import handlebar_yaw_rate_dps, yaw_rate_target_dps
from firmware_bridge.simulator.plants import plant_for
from profiles import load_profile
from profiles.schema import StepperHandlebarPlant


@pytest.fixture
def handlebar() -> StepperHandlebarPlant:
    config = load_profile("scooter").plant
    assert isinstance(config, StepperHandlebarPlant)
    return config


def test_the_scooter_yaw_has_the_measured_shape(handlebar):
    v = handlebar.nominal_speed_mps
    rate = {angle: handlebar_yaw_rate_dps(handlebar, angle, v) for angle in (0.5, 1.0, 2.0, 3.0, 4.0, 5.0)}
    assert rate[0.5] == rate[1.0] == 0.0  # no turning within +-1 degree
    assert rate[3.0] - rate[2.0] == pytest.approx(rate[4.0] - rate[3.0])  # proportional up to 4
    assert 0 < rate[5.0] - rate[4.0] < rate[4.0] - rate[3.0]  # flattening beyond
    assert handlebar_yaw_rate_dps(handlebar, -3.0, v) == -rate[3.0]  # symmetric; positive turns left


def test_the_scooter_yaw_scales_with_speed(handlebar):
    assert handlebar_yaw_rate_dps(handlebar, 3.0, 0.0) == 0.0
    assert handlebar_yaw_rate_dps(handlebar, 3.0, 3.0) == pytest.approx(2 * handlebar_yaw_rate_dps(handlebar, 3.0, 1.5))


@pytest.mark.parametrize("name", ["spherical", "scooter", "maze", "goal"])
@pytest.mark.parametrize("steer_deg", [-200.0, -30.0, -3.0, 0.0, 2.5, 60.0])
def test_the_target_is_the_yaw_rate_the_plant_settles_at(name, steer_deg):
    """What the MAVLink backend asks an autopilot for is what navrun's own plant does."""
    profile = load_profile(name)
    plant = plant_for(profile.plant)
    speed = profile.actuation.speed_mps
    dt = 0.001
    for _ in range(5000):  # 5 s: past every plant's acceleration limits
        plant.step(steer_deg, speed, dt)
    before = plant.yaw_deg
    for _ in range(1000):
        plant.step(steer_deg, speed, dt)
    settled = (plant.yaw_deg - before) / 1.0
    assert settled == pytest.approx(yaw_rate_target_dps(profile.plant, steer_deg, speed), abs=0.05)
