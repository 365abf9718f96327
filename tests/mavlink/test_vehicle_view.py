"""Whose stop it was, from the vehicle's HEARTBEATs and navrun's own requests: what navrun may do next."""

from firmware_bridge.mavlink.vehicle import MODE_GUIDED, MODE_HOLD, MODE_LOITER, VehicleView
from firmware_bridge.protocol import ControllerState, StopReason

MANUAL, RTL = 0, 11


def driving_view(guard_trips: int | None = 0) -> VehicleView:
    view = VehicleView()
    view.heartbeat(armed=False, mode=MANUAL)
    if guard_trips is not None:
        view.guard_report(guard_trips)
    view.arming()
    view.heartbeat(armed=True, mode=MODE_GUIDED)
    return view


def test_a_vehicle_waiting_disarmed_may_be_armed_and_one_armed_elsewhere_is_not_taken_over():
    view = VehicleView()
    assert view.state is None  # no HEARTBEAT yet
    view.heartbeat(armed=False, mode=MANUAL)
    assert (view.state, view.reason) == (ControllerState.DISARMED, StopReason.POWER_ON)
    someone_drives = VehicleView()
    someone_drives.heartbeat(armed=True, mode=MANUAL)
    assert (someone_drives.state, someone_drives.reason) == (ControllerState.FAILSAFE, StopReason.OVERRIDDEN)


def test_armed_in_guided_is_armed():
    view = driving_view()
    assert (view.state, view.reason) == (ControllerState.ARMED, StopReason.NONE)


def test_navruns_own_stop_is_an_estop_it_may_re_arm_from():
    view = driving_view()
    view.navrun_stopping()
    line = view.heartbeat(armed=True, mode=MODE_LOITER)
    assert (view.state, view.reason) == (ControllerState.FAILSAFE, StopReason.ESTOP)
    assert line == "the vehicle left driving for LOITER, armed: navrun's safe stop"


def test_the_guards_stop_is_a_silence_stop_when_its_report_came_first():
    view = driving_view(guard_trips=2)  # two trips before this drive are not this drive's
    view.guard_report(3)
    view.heartbeat(armed=True, mode=MODE_LOITER)
    assert view.reason is StopReason.TTL_EXPIRED
    assert "navrun's guard" in view.stopped_by


def test_a_stop_mode_without_the_guards_report_is_somebody_elses():
    view = driving_view(guard_trips=2)
    view.heartbeat(armed=True, mode=MODE_HOLD)  # the transmitter's HOLD switch, say
    assert (view.state, view.reason) == (ControllerState.FAILSAFE, StopReason.OVERRIDDEN)
    view.guard_report(3)  # a guard trip reported after the stop was seen does not change whose it was
    assert view.reason is StopReason.OVERRIDDEN


def test_another_mode_or_a_disarm_by_someone_else_is_theirs():
    switched = driving_view()
    line = switched.heartbeat(armed=True, mode=RTL)
    assert switched.reason is StopReason.OVERRIDDEN
    assert line.startswith("the vehicle left driving for RTL, armed: not navrun's doing")
    disarmed = driving_view()
    disarmed.heartbeat(armed=False, mode=MODE_GUIDED)
    assert (disarmed.state, disarmed.reason) == (ControllerState.DISARMED, StopReason.DISARM)


def test_arming_again_starts_a_new_account():
    view = driving_view()
    view.navrun_stopping()
    view.heartbeat(armed=True, mode=MODE_LOITER)
    view.arming()
    view.heartbeat(armed=True, mode=MODE_GUIDED)
    view.heartbeat(armed=True, mode=MANUAL)  # this time it was not navrun
    assert view.reason is StopReason.OVERRIDDEN
