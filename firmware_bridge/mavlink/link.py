"""navrun's loop steering an ArduPilot Rover over MAVLink, through the calls it makes of MotorLink.

navrun is the autopilot's companion computer. Each DRIVE becomes a GUIDED target in the body frame:
the forward speed, and the yaw rate the profile's plant would turn at for that steering
(firmware_bridge.kinematics), so a model drives alike on navrun's own plant and on the autopilot's.
The target's time_boot_ms carries its expiry on the autopilot's clock, estimated with TIMESYNC, for
the guard script on the vehicle (navrun_guard.lua) that stops the rover once the targets expire.

The vehicle's state is its HEARTBEAT (streamed at 10 Hz): ARMED is armed in GUIDED, and a stop says
whose it was (vehicle.py). Arming is GUIDED, then arm, resent until the HEARTBEAT shows both. A safe
stop is a zero target, which brakes at once, and LOITER, which keeps braking and leaves GUIDED, so
that nothing navrun sends after it moves the vehicle; HOLD where LOITER is refused.
"""

import logging
import math
import statistics
import time
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from typing import Any

import serial
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from firmware_bridge.clock_sync import ClockSync, SyncSample
from firmware_bridge.errors import LinkError
from firmware_bridge.kinematics import PlantConfig, yaw_rate_target_dps
from firmware_bridge.link import MAX_TTL_MS, DriveCommand, LinkConfig, LinkStats, Wire, within_limits
from firmware_bridge.mavlink.statustext import (
    ChunkJoiner,
    Refusals,
    StatusText,
    says_why_arming_failed,
    says_why_mode_failed,
)
from firmware_bridge.mavlink.transport import open_port
from firmware_bridge.mavlink.url import MavlinkEndpoint, parse_mavlink_url
from firmware_bridge.mavlink.vehicle import MODE_GUIDED, STOP_MODES, VehicleView, mode_name
from firmware_bridge.port_io import PortIO
from firmware_bridge.port_keeper import PortKeeper
from firmware_bridge.protocol import ControllerState, EstopReason, Telemetry
from profiles.schema import HolonomicPlant

log = logging.getLogger("navrun.mavlink")

MS = 1_000_000
HEARTBEAT_INTERVAL_NS = 500 * MS  # navrun's own HEARTBEAT, at 2 Hz
TIMESYNC_FAST_NS = 100 * MS  # until the first few round trips are in
TIMESYNC_SLOW_NS = 1000 * MS
TIMESYNC_FAST_SAMPLES = 5
REBOOT_BACKSTEP_MS = 1000  # the autopilot's clock stepping back this far is a reboot
MAX_MESSAGES_PER_POLL = 500
STOP_ACK_WAIT_NS = 500 * MS
ROUND_TRIPS_KEPT = 64
# Each arming attempt makes the autopilot run its pre-arm checks and say each failure: not faster.
ARM_RETRY_NS = 500 * MS
TEXT_REPEAT_NS = 10_000 * MS
GUARD_SILENCE_NS = 3000 * MS  # the guard reports once a second
NO_GUARD = (
    "navrun does not arm this vehicle: navrun's guard script is not running on it (no NAVR_TRIPS for 3 s); "
    "navrun check says what is missing (docs/mavlink.md)"
)
# The vehicle's messages navrun asks for (SET_MESSAGE_INTERVAL), in Hz. 25 Hz is the most a rover at
# its default SCHED_LOOP_RATE of 50 sends; the HEARTBEAT at 10 Hz says a mode change within 0.1 s.
STREAMS_HZ = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 10,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 25,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 25,
    mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 25,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 2,
}
# Velocity and yaw rate only: position, acceleration and yaw are ignored (SET_POSITION_TARGET_LOCAL_NED).
VELOCITY_AND_YAW_RATE = 0b0000_0101_1100_0111
OMNI_FRAME_TYPES = (1, 2, 3)  # Rover's FRAME_TYPE: omni3, omnix, omniplus: the rovers that strafe
GUARD_VALUE = "NAVR_TRIPS"
SEVERITY_LEVEL = (logging.ERROR,) * 4 + (logging.WARNING, logging.INFO, logging.INFO, logging.DEBUG)


@dataclass(slots=True)
class VehicleStats:
    messages_received: int = 0
    messages_dropped: int = 0  # past MAX_MESSAGES_PER_POLL in one poll
    bad_data: int = 0  # runs of bytes that were no valid MAVLink message (a CRC, a prefix, an unknown id)
    statustexts: int = 0
    targets_sent: int = 0
    mode_requests: int = 0
    arm_requests: int = 0
    arm_refusals: int = 0
    mode_refusals: int = 0  # GUIDED refused while arming
    stop_requests: int = 0
    stop_refusals: int = 0


class _Writer:
    """What pymavlink's encoder writes to: the link's current port."""

    def __init__(self, link: "MavlinkLink") -> None:
        self._link = link

    def write(self, data: bytes) -> None:
        self._link._write(data)


class MavlinkLink:
    def __init__(
        self,
        config: LinkConfig,
        plant: PlantConfig,
        clock: Callable[[], int] = time.monotonic_ns,
        opener: Callable[[MavlinkEndpoint, float], Any] = open_port,
        on_text: Callable[[str], None] | None = None,
        on_servos: Callable[[int, tuple[int, ...]], None] | None = None,
    ) -> None:
        """on_text: called with each STATUSTEXT the vehicle sends, as well as its log line.
        on_servos: called with each SERVO_OUTPUT_RAW: its time on the vehicle (us), and outputs 1 to 8."""
        for name in ("mavlink_system_id", "mavlink_component_id"):
            if not 1 <= getattr(config, name) <= 255:
                raise ValueError(f"link.{name} = {getattr(config, name)}: a MAVLink id is 1 to 255")
        self.config = config
        self.endpoint = parse_mavlink_url(config.url)
        self.plant = plant
        self.stats = LinkStats()
        self.vehicle_stats = VehicleStats()
        self.view = VehicleView()
        self._clock = clock
        self._opener = opener
        self._on_text = on_text
        self._on_servos = on_servos
        reconnect = (config.reconnect_min_ms, config.reconnect_max_ms)
        self._ports = PortKeeper(self._open_port, self._on_port_opened, self.stats, config.url, *reconnect)
        self._mav = mavlink.MAVLink(_Writer(self), config.mavlink_system_id, config.mavlink_component_id)
        self._mav.robust_parsing = True  # bad bytes become BAD_DATA, counted, instead of an exception
        self._target: tuple[int, int] | None = None  # the rover's (system, component)
        self._not_a_rover = ""
        self.params: dict[str, float] = {}  # the vehicle's parameters read so far (request_params)
        self._sync = ClockSync(config.clock_drift_ppm)
        self._timesyncs: dict[int, int] = {}  # ts1 sent -> when (host ns), for the replies
        self._round_trips_ms: deque[float] = deque(maxlen=ROUND_TRIPS_KEPT)
        self._next_timesync_ns = 0
        self._boot_ms: int | None = None  # the autopilot's clock, last seen
        self._clock_seen = False  # a reading of it since this port opened: a reboot would show
        self._next_heartbeat_ns = 0
        self._last_message_ns: int | None = None
        self._guard_heard_ns: int | None = None  # the guard's latest NAVR_TRIPS
        self._found_ns = 0  # when the rover's HEARTBEAT was first heard on this port
        self._telemetry: Telemetry | None = None
        self._speed_mps = 0.0
        self._yaw_rate_dps = 0.0
        self._yaw_rad = 0.0
        self._servos: tuple[int, ...] = ()
        self._battery_v: float | None = None
        self._battery_pct: int | None = None
        self._handshake = False
        self._arm_sent_ns = 0
        self._refusals = Refusals()
        self._chunks = ChunkJoiner()
        self._texts_logged: dict[str, int] = {}  # a STATUSTEXT -> when it was last logged
        self._stop_sent_ns: int | None = None
        self.stop_ack_ms: list[float] = []  # navrun's stop mode requested -> the vehicle's ACCEPTED
        self._seq = 0
        self._sent_ns = 0

    # -- lifetime ------------------------------------------------------------------------------------
    def open(self) -> "MavlinkLink":
        if not self._ports.open(self._clock()):
            raise LinkError(f"cannot open {self.config.url}: {self._ports.last_error}")
        return self

    def close(self) -> None:
        """After a stop navrun asked for, waits (at most STOP_ACK_WAIT_NS) for the vehicle to accept it,
        so that the stop that ends a run is known to have landed."""
        deadline = self._clock() + STOP_ACK_WAIT_NS
        while self.stop_pending and self._ports.port is not None and self._clock() < deadline:
            self.poll()
            time.sleep(0.002)
        self._ports.close()

    def __enter__(self) -> "MavlinkLink":
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- what the loop reads -------------------------------------------------------------------------
    @property
    def connected(self) -> bool:
        return self._ports.port is not None

    @property
    def healthy(self) -> bool:
        return (
            self._ports.port is not None
            and self._target is not None
            and self._clock_seen
            and (self.guard_running or not self.view.driving)
            and self._last_message_ns is not None
            and self._clock() - self._last_message_ns <= self.config.telemetry_timeout_ms * MS
        )

    @property
    def telemetry(self) -> Telemetry | None:
        return self._telemetry

    @property
    def controller_state(self) -> ControllerState | None:
        return self.view.state

    @property
    def needs_arm(self) -> bool:
        stopped = self.view.state in (ControllerState.DISARMED, ControllerState.FAILSAFE)
        return self.healthy and not self._handshake and stopped and self.guard_running

    @property
    def guard_running(self) -> bool:
        """navrun's guard script has reported lately: without it, a dead navrun's last target would
        drive the rover for 3 s, so navrun does not arm one, and stops one whose guard falls silent."""
        heard = self._guard_heard_ns
        return heard is not None and self._clock() - heard <= GUARD_SILENCE_NS

    @property
    def arming(self) -> bool:
        return self._handshake

    @property
    def synced(self) -> bool:
        return self._sync.synced

    @property
    def clock_sync(self) -> ClockSync:
        return self._sync

    @property
    def last_sent_seq(self) -> int:
        return (self._seq - 1) & 0xFF

    @property
    def last_sent_ns(self) -> int:
        return self._sent_ns

    @property
    def wire(self) -> Wire | None:
        """Only a pty under lockstep has one: an autopilot is never a lockstep world's."""
        return None

    @property
    def crc_errors(self) -> int:
        return self.vehicle_stats.bad_data

    @property
    def speed_mps(self) -> float:
        """The vehicle's forward speed, from its LOCAL_POSITION_NED."""
        return self._speed_mps

    @property
    def yaw_rate_dps(self) -> float:
        """Its yaw rate from ATTITUDE, positive to the left as navrun's steering."""
        return self._yaw_rate_dps

    @property
    def round_trip_p50_ms(self) -> float:
        """The median of the latest TIMESYNC round trips: the link's typical one, where the clock
        estimate keeps its best."""
        return statistics.median(self._round_trips_ms) if self._round_trips_ms else math.nan

    @property
    def stop_pending(self) -> bool:
        """navrun asked for a stop mode and the vehicle has not yet accepted it."""
        return self._stop_sent_ns is not None

    @property
    def refusal(self) -> str:
        """Why the vehicle last refused to arm or to change mode, in its own words; '' if it has not."""
        return self._refusals.latest

    def late_cause(self) -> str:
        """An autopilot never refuses a target as late: its guard stops the vehicle instead."""
        return ""

    def keep_output(self) -> None:
        """An autopilot is never a lockstep world's, and nothing here discards output."""

    def counters(self) -> dict[str, int]:
        return {**asdict(self.stats), **asdict(self.vehicle_stats)}

    def vehicle_section(self) -> dict[str, Any]:
        """The vehicle, for the run report: what its telemetry last said."""
        view = self.view
        return {
            "system_id": None if self._target is None else self._target[0],
            "mode": None if view.armed is None else mode_name(view.mode),
            "armed": view.armed,
            "stopped_by": view.stopped_by,
            "guard": None if view.guard_trips is None else {"trips": view.guard_trips},
            "speed_mps": round(self._speed_mps, 3),
            "yaw_rate_dps": round(self._yaw_rate_dps, 2),
            "servo_outputs_us": list(self._servos),
            "battery_v": self._battery_v,
            "battery_pct": self._battery_pct,
            "refusal": self._refusals.latest,
            "stop_ack_ms": _spread(self.stop_ack_ms),
        }

    # -- starting ------------------------------------------------------------------------------------
    def wait_for_controller(self, timeout_s: float = 1.0, sleep: Callable[[float], None] = time.sleep) -> Telemetry:
        """Until a rover's HEARTBEAT and a clock estimate are in, and its guard has reported (or has
        had GUARD_SILENCE_NS to: the refusal to arm without it comes later, in one line). Raises
        LinkError naming what to check, or ValueError for a profile the vehicle cannot drive (one that
        strafes on a rover that cannot)."""
        deadline = self._clock() + round(timeout_s * 1e9)
        holonomic = isinstance(self.plant, HolonomicPlant)
        while self._clock() < deadline:
            self.poll()
            if self._not_a_rover:
                raise LinkError(f"{self.config.url}: {self._not_a_rover}, not a ground rover: navrun drives Rover")
            guard_known = self.guard_running or self._clock() - self._found_ns > GUARD_SILENCE_NS
            found = self._telemetry is not None and self.synced and guard_known
            frame_type = self.params.get("FRAME_TYPE")
            if found and (not holonomic or frame_type is not None):
                if holonomic and frame_type not in OMNI_FRAME_TYPES:
                    raise ValueError(
                        f"{self.config.url}: the profile strafes (a holonomic plant), and this rover's "
                        f"FRAME_TYPE {frame_type:g} cannot; drive it with a profile that turns"
                    )
                assert self._telemetry is not None
                return self._telemetry
            sleep(0.01)
        if self._telemetry is not None and self.synced and not holonomic:
            return self._telemetry  # the guard has not reported in time: arming waits for it
        if self._telemetry is not None:
            raise LinkError(f"{self.config.url}: the rover answers but not to TIMESYNC within {timeout_s:g} s")
        serial_port = self.endpoint.kind == "serial"
        where = "the wiring, SERIALn_PROTOCOL = 2 and SERIALn_BAUD = ?baud=" if serial_port else "the address"
        raise LinkError(f"no HEARTBEAT from an autopilot on {self.config.url} within {timeout_s:g} s: check {where}")

    def request_params(self, names: list[str]) -> None:
        """Ask for these parameters; their values land in params as they come (PARAM_VALUE)."""
        if self._target is None:
            return
        for name in names:
            self._write_message(self._mav.param_request_read_encode(*self._target, name.encode(), -1))

    # -- commands ------------------------------------------------------------------------------------
    def send(self, command: DriveCommand) -> DriveCommand | None:
        """One GUIDED target that expires ttl_ms from now on the autopilot's clock; what was asked, or
        None if nothing was sent (no clock estimate, no rover, no port)."""
        self._ports.check_not_closed()
        if not self._sync.synced or self._target is None:
            self.stats.unsynced_commands += 1
            return None
        limited = within_limits(command, self.config)
        self.stats.commands_clipped += limited != command
        floor = min(MAX_TTL_MS, self.config.mavlink_min_ttl_ms)  # an autopilot's (profiles.schema.Link)
        sent = replace(limited, ttl_ms=max(limited.ttl_ms, floor))
        if not self._send_target(sent.steer_deg, sent.speed_mps, sent.lateral_mps, sent.ttl_ms):
            return None
        self.stats.commands_sent += 1
        return sent

    def arm(self) -> None:
        """GUIDED, then arm: resent from poll() until the HEARTBEAT shows both, or the vehicle refuses."""
        self._refusals.clear()
        if not self.guard_running:
            self._refusals.note(NO_GUARD)
            return
        self._handshake = True
        self.view.arming()
        self._send_arm_step(self._clock())

    def safe_stop(self, reason: EstopReason = EstopReason.SUPERVISOR) -> bool:
        """A zero target, then LOITER. Only a vehicle armed in GUIDED is navrun's to stop: one that
        somebody switched to another mode is theirs, and stays in it; a disarmed one cannot move."""
        self._handshake = False
        if self._ports.port is None or self._target is None or not self.view.driving:
            return False
        self.view.navrun_stopping()
        if self._sync.synced:
            self._send_target(0.0, 0.0, 0.0, MAX_TTL_MS)
        self._stop_sent_ns = self._clock()
        self._request_mode(STOP_MODES[0])
        self.vehicle_stats.stop_requests += 1
        self.stats.estops_sent += 1
        return True

    def disarm(self) -> bool:
        self._handshake = False
        if self._target is None:
            return False
        self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        return self._ports.port is not None

    # -- receiving -----------------------------------------------------------------------------------
    def poll(self) -> Telemetry | None:
        """Read what has arrived without blocking; returns the vehicle's state if a message changed it.
        Also sends what is due: navrun's HEARTBEAT, TIMESYNC, and the arming steps."""
        now = self._clock()
        if not self._ports.ensure(now):
            return None
        assert self._ports.port is not None
        try:
            data = self._ports.port.read_available()
        except (serial.SerialException, OSError):
            self._lose_port(now)
            return None
        now = self._clock()
        before = self._telemetry
        messages = self._mav.parse_buffer(data) or []
        # Bounded, so that a flood cannot hold the tick; what is left out is counted, never lost unsaid.
        self.vehicle_stats.messages_dropped += max(0, len(messages) - MAX_MESSAGES_PER_POLL)
        for message in messages[:MAX_MESSAGES_PER_POLL]:
            self._on_message(message, now)
        for said in self._chunks.stale(now):
            self._on_text_said(said, now)
        self._refusals.expire(now)
        self._send_due(now)
        return self._telemetry if self._telemetry is not before else None

    def _on_message(self, message: Any, now_ns: int) -> None:
        kind = message.get_type()
        if kind == "BAD_DATA":
            self.vehicle_stats.bad_data += 1
            return
        if kind == "HEARTBEAT" and self._target is None:
            self._discover(message)
        if self._target is None or (message.get_srcSystem(), message.get_srcComponent()) != self._target:
            return  # a ground station's, another component's, or navrun's own echoed by a router
        self.vehicle_stats.messages_received += 1
        self._last_message_ns = now_ns
        handler = getattr(self, f"_on_{kind.lower()}", None)
        if handler is not None:
            handler(message, now_ns)

    def _discover(self, heartbeat: Any) -> None:
        if heartbeat.autopilot != mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA or heartbeat.get_srcComponent() != 1:
            return  # not an autopilot: a ground station, a camera, another companion
        if heartbeat.type != mavlink.MAV_TYPE_GROUND_ROVER:
            name = _enum_name("MAV_TYPE", heartbeat.type)
            self._not_a_rover = f"the autopilot (system {heartbeat.get_srcSystem()}) is a {name}"
            return
        self._target = (heartbeat.get_srcSystem(), heartbeat.get_srcComponent())
        self._found_ns = self._clock()
        self._request_streams()
        if isinstance(self.plant, HolonomicPlant):
            self.request_params(["FRAME_TYPE"])

    def _on_heartbeat(self, message: Any, now_ns: int) -> None:
        if not self._clock_seen:
            # After a reconnect, the vehicle's state waits for its clock: if it rebooted, a
            # disarmed vehicle is a new one (POWER_ON), not one that somebody disarmed.
            return
        armed = bool(message.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        stopped = self.view.heartbeat(armed, message.custom_mode)
        if stopped:
            log.warning("%s", stopped)
        if self._handshake and self.view.driving:
            self._handshake = False
        self._update_telemetry()

    def _on_named_value_float(self, message: Any, now_ns: int) -> None:
        if message.name == GUARD_VALUE:
            self._guard_heard_ns = now_ns
            self._refusals.withdraw(NO_GUARD)
            self.view.guard_report(round(message.value))

    def _on_command_ack(self, message: Any, now_ns: int) -> None:
        accepted = message.result == mavlink.MAV_RESULT_ACCEPTED
        result = _enum_name("MAV_RESULT", message.result)
        if message.command == mavlink.MAV_CMD_DO_SET_MODE and self._stop_sent_ns is not None:
            if accepted:
                self.stop_ack_ms.append((now_ns - self._stop_sent_ns) / MS)
                self._stop_sent_ns = None
            elif self.view.mode == MODE_GUIDED:
                self.vehicle_stats.stop_refusals += 1
                first, second = (mode_name(mode) for mode in STOP_MODES)
                log.warning("the vehicle refused %s (%s); asking for %s", first, result, second)
                self._stop_sent_ns = None
                self._request_mode(STOP_MODES[1])
            return
        if not self._handshake or accepted:
            return
        if message.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            self.vehicle_stats.arm_refusals += 1
            self._refusals.refused(f"the vehicle refused to arm ({result})", says_why_arming_failed, now_ns)
        elif message.command == mavlink.MAV_CMD_DO_SET_MODE:
            self.vehicle_stats.mode_refusals += 1
            self._refusals.refused(f"the vehicle refused GUIDED ({result})", says_why_mode_failed, now_ns)

    def _on_statustext(self, message: Any, now_ns: int) -> None:
        for said in self._chunks.feed(message.severity, message.text, message.id, message.chunk_seq, now_ns):
            self._on_text_said(said, now_ns)

    def _on_text_said(self, said: StatusText, now_ns: int) -> None:
        """One whole text from the vehicle: a log line at its severity, and a refusal's reason."""
        self.vehicle_stats.statustexts += 1
        text = said.text
        self._refusals.heard(text, now_ns)
        level = SEVERITY_LEVEL[min(said.severity, len(SEVERITY_LEVEL) - 1)]
        # A text the vehicle repeats (a failed pre-arm check at every attempt) is logged once a while.
        if now_ns - self._texts_logged.get(text, -TEXT_REPEAT_NS) >= TEXT_REPEAT_NS:
            self._texts_logged[text] = now_ns
            log.log(level, "vehicle: %s", text)
        if self._on_text is not None:
            self._on_text(text)

    def _on_timesync(self, message: Any, now_ns: int) -> None:
        sent_ns = self._timesyncs.pop(message.ts1, None)
        if message.tc1 == 0 or sent_ns is None:
            return  # a request from someone else, or a reply to a request this link did not send
        self._note_clock(message.tc1 // MS)
        self._sync.add(SyncSample(sent_ns, now_ns, message.tc1 // MS, 0))
        self._round_trips_ms.append((now_ns - sent_ns) / MS)

    def _on_attitude(self, message: Any, now_ns: int) -> None:
        self._note_clock(message.time_boot_ms)
        self._yaw_rad = message.yaw
        self._yaw_rate_dps = -math.degrees(message.yawspeed)  # NED's positive yaw is clockwise

    def _on_local_position_ned(self, message: Any, now_ns: int) -> None:
        # Forward speed: the NED velocity along the heading.
        self._speed_mps = message.vx * math.cos(self._yaw_rad) + message.vy * math.sin(self._yaw_rad)
        self._update_telemetry()

    def _on_servo_output_raw(self, message: Any, now_ns: int) -> None:
        self._servos = tuple(getattr(message, f"servo{i}_raw") for i in range(1, 9))
        if self._on_servos is not None:
            self._on_servos(message.time_usec, self._servos)

    def _on_sys_status(self, message: Any, now_ns: int) -> None:
        self._battery_v = None if message.voltage_battery == 0xFFFF else message.voltage_battery / 1000
        self._battery_pct = None if message.battery_remaining < 0 else message.battery_remaining

    def _on_param_value(self, message: Any, now_ns: int) -> None:
        self.params[message.param_id] = message.param_value

    def _note_clock(self, boot_ms: int) -> None:
        """A reboot shows as the autopilot's clock stepping back: its state and clock are new."""
        if self._boot_ms is not None and boot_ms < self._boot_ms - REBOOT_BACKSTEP_MS:
            self.stats.controller_resets += 1
            self._sync.reset()
            self._timesyncs.clear()
            self._request_streams()
            log.warning("the autopilot rebooted (its clock went from %d to %d ms)", self._boot_ms, boot_ms)
            self.view.rebooted()
            self._handshake = False
            self._telemetry = None
        self._boot_ms = boot_ms
        self._clock_seen = True

    def _update_telemetry(self) -> None:
        state = self.view.state
        if state is None:
            return
        reason = self.view.reason
        self.stats.telemetry_received += 1
        self._telemetry = Telemetry(
            state=state,
            reason=reason,
            last_seq=self.last_sent_seq,
            last_seq_age_ms=0,
            crc_errors=0,
            seq_gaps=0,
            rejected=0,
            late_rejected=0,
            steer_cdeg=0,
            speed_mm_s=round(self._speed_mps * 1000),
            enc_left=0,
            enc_right=0,
            uptime_ms=(self._boot_ms or 0) & 0xFFFFFFFF,
        )

    # -- sending -------------------------------------------------------------------------------------
    def _send_target(self, steer_deg: float, speed_mps: float, lateral_mps: float, ttl_ms: float) -> bool:
        assert self._target is not None
        now = self._clock()
        # Rounded down to the autopilot's millisecond, so quantisation never makes it later.
        expires_ms = int(self._sync.controller_ns(now) // MS + ttl_ms) & 0xFFFFFFFF
        yaw_rate = math.radians(yaw_rate_target_dps(self.plant, steer_deg, speed_mps))
        # Body frame NED: x forward, y right, yaw positive clockwise; navrun's left is positive.
        self._sent_ns = now
        self._seq += 1
        written = self._write_message(
            self._mav.set_position_target_local_ned_encode(
                expires_ms,
                *self._target,
                mavlink.MAV_FRAME_BODY_NED,
                VELOCITY_AND_YAW_RATE,
                0,
                0,
                0,
                speed_mps,
                -lateral_mps,
                0,
                0,
                0,
                0,
                0,
                -yaw_rate,
            )
        )
        self.vehicle_stats.targets_sent += written
        return written

    def _send_arm_step(self, now_ns: int) -> None:
        self._arm_sent_ns = now_ns
        if self.view.mode != MODE_GUIDED:
            self._request_mode(MODE_GUIDED)
        elif not self.view.armed:
            self.stats.arm_requests += 1
            self.vehicle_stats.arm_requests += 1
            self._command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)

    def _request_mode(self, mode: int) -> None:
        self.vehicle_stats.mode_requests += 1
        self._command(mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)

    def _command(self, command: int, *params: float) -> None:
        if self._target is None:
            return
        values = [*params, 0, 0, 0, 0, 0, 0, 0][:7]
        self._write_message(self._mav.command_long_encode(*self._target, command, 0, *values))

    def _request_streams(self) -> None:
        for message_id, hz in STREAMS_HZ.items():
            self.request_stream(message_id, hz)

    def request_stream(self, message_id: int, hz: float) -> None:
        """Ask the vehicle to send a message at hz (MAV_CMD_SET_MESSAGE_INTERVAL)."""
        self._command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, message_id, 1e6 / hz)

    def _send_due(self, now_ns: int) -> None:
        if now_ns >= self._next_heartbeat_ns:
            self._next_heartbeat_ns = now_ns + HEARTBEAT_INTERVAL_NS
            self._write_message(
                self._mav.heartbeat_encode(
                    mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE
                )
            )
        if self._target is not None and now_ns >= self._next_timesync_ns:
            fast = self._sync.samples < TIMESYNC_FAST_SAMPLES
            self._next_timesync_ns = now_ns + (TIMESYNC_FAST_NS if fast else TIMESYNC_SLOW_NS)
            self._timesyncs = {ts: sent for ts, sent in self._timesyncs.items() if now_ns - sent < TIMESYNC_SLOW_NS}
            self._timesyncs[now_ns] = now_ns
            self._write_message(self._mav.timesync_encode(0, now_ns))
        if self._target is not None and not self.guard_running and now_ns - self._found_ns > GUARD_SILENCE_NS:
            self._refusals.note(NO_GUARD)  # once: the supervisor waits, as needs_arm stays false
        if self._handshake and not self.view.driving and now_ns - self._arm_sent_ns >= ARM_RETRY_NS:
            self._send_arm_step(now_ns)

    def _write_message(self, message: Any) -> bool:
        if self._ports.port is None:
            return False
        frames_before = self.stats.frames_sent
        self._mav.send(message)
        return self.stats.frames_sent > frames_before

    def _write(self, data: bytes) -> None:
        """pymavlink's writer: one encoded message. A full buffer drops it; a lost port is reconnected."""
        if self._ports.port is None:
            return
        try:
            self._ports.port.write(data)
        except serial.SerialTimeoutException:
            self.stats.write_timeouts += 1
            return
        except (serial.SerialException, OSError):
            self._lose_port(self._clock())
            return
        self.stats.frames_sent += 1
        self.stats.bytes_written += len(data)

    # -- the port ------------------------------------------------------------------------------------
    def _open_port(self) -> PortIO:
        port = self._opener(self.endpoint, self.config.write_timeout_ms / 1000)
        port.reset_input_buffer()
        return PortIO(port, self.config.write_timeout_ms / 1000)

    def _on_port_opened(self) -> None:
        self._sync.reset()  # the autopilot behind the port may be another, or rebooted
        self._timesyncs.clear()
        self._target = None  # found again by its HEARTBEAT; streams asked for again
        self._clock_seen = False

    def _lose_port(self, now_ns: int) -> None:
        self._ports.lose(now_ns)
        self._handshake = False


def _enum_name(enum: str, value: int) -> str:
    entries = mavlink.enums[enum]
    return entries[value].name if value in entries else str(value)


def _spread(values: list[float]) -> dict[str, float] | None:
    if not values:
        return None
    ordered = sorted(values)
    return {"n": len(ordered), "p50": round(ordered[len(ordered) // 2], 3), "max": round(ordered[-1], 3)}
