"""What navrun knows of an ArduPilot Rover from its messages, as the controller state the loop and the
supervisor already understand: ARMED is armed in GUIDED; a stop says whose it was.

Whose stop it was decides what navrun may do next, as with its own controller: a stop navrun commanded
(ESTOP) or its guard script's (TTL_EXPIRED, the vehicle's own silence stop) may be re-armed by the
supervisor's rules; one by anybody else (the RC transmitter, a ground station, a failsafe of the
autopilot's) never is: DISARM when the vehicle was disarmed, OVERRIDDEN when it was switched to
another mode. Pure: the link feeds it messages' contents and navrun's own requests.
"""

from dataclasses import dataclass

from firmware_bridge.protocol import ControllerState, StopReason

MODE_HOLD, MODE_LOITER, MODE_GUIDED = 4, 5, 15
STOP_MODES = (MODE_LOITER, MODE_HOLD)  # the modes navrun and its guard stop a rover in, best first
ROVER_MODES = {
    0: "MANUAL",
    1: "ACRO",
    3: "STEERING",
    4: "HOLD",
    5: "LOITER",
    6: "FOLLOW",
    7: "SIMPLE",
    8: "DOCK",
    9: "CIRCLE",
    10: "AUTO",
    11: "RTL",
    12: "SMART_RTL",
    15: "GUIDED",
    16: "INITIALISING",
}
SOMEONE_ELSE = "the RC transmitter, a ground station, or a failsafe of the autopilot's"


def mode_name(mode: int) -> str:
    return ROVER_MODES.get(mode, f"mode {mode}")


@dataclass
class VehicleView:
    armed: bool | None = None  # None until the first HEARTBEAT
    mode: int = -1
    guard_trips: int | None = None  # NAVR_TRIPS as last reported; None: no guard heard from
    _trips_at_arm: int | None = None
    _navrun_stop = False  # navrun asked for a stop mode since it last armed
    _drove = False  # seen armed in GUIDED since navrun last armed it
    _reason = StopReason.POWER_ON
    stopped_by = ""  # who stopped it, in words, once a stop is seen

    def heartbeat(self, armed: bool, mode: int) -> str:
        """A HEARTBEAT's state; returns a line to log when this is the moment the vehicle stopped."""
        self.armed, self.mode = armed, mode
        if self.driving:
            self._drove = True
            self.stopped_by = ""
            return ""
        if not self._drove or self.stopped_by:
            return ""
        self._reason, self.stopped_by = self._who_stopped()
        return f"the vehicle left driving for {self._describe()}: {self.stopped_by}"

    def guard_report(self, trips: int) -> None:
        """NAVR_TRIPS: the guard's count of its stops since the autopilot booted."""
        if self._trips_at_arm is None and not self._drove:
            self._trips_at_arm = trips  # the first report since navrun armed: the count to exceed
        self.guard_trips = trips

    def arming(self) -> None:
        """navrun starts arming: what happened before is no longer this drive's."""
        self._trips_at_arm = self.guard_trips
        self._navrun_stop = False
        self._drove = False
        self.stopped_by = ""

    def rebooted(self) -> None:
        """The autopilot restarted: nothing seen before is true of it now."""
        self.armed, self.mode, self.guard_trips = None, -1, None
        self._trips_at_arm = None
        self._navrun_stop = self._drove = False
        self.stopped_by = ""

    def navrun_stopping(self) -> None:
        self._navrun_stop = True

    @property
    def driving(self) -> bool:
        return bool(self.armed) and self.mode == MODE_GUIDED

    @property
    def state(self) -> ControllerState | None:
        if self.armed is None:
            return None
        if self.driving:
            return ControllerState.ARMED
        return ControllerState.FAILSAFE if self.armed else ControllerState.DISARMED

    @property
    def reason(self) -> StopReason:
        if self.driving:
            return StopReason.NONE
        if not self._drove:
            # Never driven by this navrun: a vehicle that waits disarmed may be armed; one armed in
            # another mode is somebody's, and navrun does not take it over.
            return StopReason.POWER_ON if not self.armed else StopReason.OVERRIDDEN
        return self._reason

    def _who_stopped(self) -> tuple[StopReason, str]:
        if self._navrun_stop:
            return StopReason.ESTOP, "navrun's safe stop"
        baseline, trips = self._trips_at_arm, self.guard_trips
        guard_tripped = baseline is not None and trips is not None and trips > baseline
        if guard_tripped and self.armed and self.mode in STOP_MODES:
            return StopReason.TTL_EXPIRED, "navrun's guard on the autopilot: its targets had expired"
        if not self.armed:
            return StopReason.DISARM, f"disarmed, not by navrun ({SOMEONE_ELSE}); navrun stays stopped"
        return StopReason.OVERRIDDEN, f"not navrun's doing ({SOMEONE_ELSE}); navrun stays stopped"

    def _describe(self) -> str:
        return f"{mode_name(self.mode)}, armed" if self.armed else f"{mode_name(self.mode)}, disarmed"
