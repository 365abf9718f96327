"""`navrun hil --port mavlink:URL`: navrun's safety checks against an ArduPilot Rover, judged from the
vehicle's own telemetry. The vehicle must be disarmed, with room to drive a few metres.

The script, at the profile's rate:
1. targets while disarmed: the rover must not move;
2. arm (GUIDED, then arm) and drive a turn as the profile's plant would: the speed and yaw rate
   the rover settles at must be within SPEED_TOLERANCE and YAW_TOLERANCE of what was asked; then
   steering steps, left and right, to measure the time from a command to the steering output;
3. fall silent: the guard on the vehicle must stop it, within STOP_BOUND_MS of the last target
   (as the guard measures it, on the vehicle's clock), in a stop mode navrun may re-arm from;
4. re-arm and drive again;
5. navrun's safe stop: acknowledged within one period plus the link's round trip (the median of
   its TIMESYNC round trips); targets sent
   after it must not move the rover, which comes to rest and stays there. Then it is disarmed.
"""

import math
import re
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

from firmware_bridge.errors import LinkError
from firmware_bridge.kinematics import yaw_rate_target_dps
from firmware_bridge.link import DriveCommand, LinkConfig
from firmware_bridge.mavlink.link import MavlinkLink, mavlink
from firmware_bridge.mavlink.vehicle import STOP_MODES, mode_name
from firmware_bridge.protocol import ControllerState, EstopReason, StopReason
from firmware_bridge.ratekeeper import Overrun, Ratekeeper
from profiles import Profile

MS = 1_000_000
STOP_BOUND_MS = 500  # after navrun's last target: the bound for a dead navrun or a cut link
SPEED_TOLERANCE = 0.15  # of the speed asked
YAW_TOLERANCE = (0.2, 3.0)  # of the yaw rate asked, plus degrees per second
REST_MPS = 0.05
POLL_S = 0.001
MOTION_MPS = 0.1  # a rise in speed this large is the vehicle acting on a target, not telemetry noise
STARTUP_TIMEOUT_S = 10.0
ARM_TIMEOUT_S = 10.0
SETTLE_S = 3.0  # driving before the speed and yaw rate are judged
JUDGE_S = 2.0  # and over how long
SERVO_HZ = 50  # the most a rover at its default SCHED_LOOP_RATE sends
SERVO_STEPS = 10
STEP_S = 0.5
SERVO_MOVED_US = 10  # a steering output this far from where it was: the step has reached the servo
GUARD_LINE = re.compile(r"navrun guard: no target for (\d+) ms")


@dataclass
class Trace:
    """The vehicle's speed and yaw rate, tick by tick, as its telemetry last reported them."""

    speed: list[float] = field(default_factory=list)
    yaw_rate: list[float] = field(default_factory=list)

    def add(self, speed_mps: float, yaw_rate_dps: float) -> None:
        self.speed.append(speed_mps)
        self.yaw_rate.append(yaw_rate_dps)

    def mean_of_last(self, fraction: float) -> tuple[float, float]:
        start = int(len(self.speed) * (1 - fraction))
        speed, yaw = self.speed[start:], self.yaw_rate[start:]
        return sum(speed) / max(1, len(speed)), sum(yaw) / max(1, len(yaw))

    def fastest(self) -> float:
        return max(self.speed, default=0.0)

    def sped_up(self) -> float:
        """The most the speed rose above its lowest so far: 0 for a vehicle that only slows."""
        lowest, rise = math.inf, 0.0
        for speed in self.speed:
            lowest = min(lowest, speed)
            rise = max(rise, speed - lowest)
        return rise


class RoverTrial:
    def __init__(self, profile: Profile, port: str, progress: Callable[[str], None] | None) -> None:
        self.profile = profile
        config = LinkConfig.from_profile(profile, port)
        self.link = MavlinkLink(config, profile.plant, on_text=self._on_text, on_servos=self._on_servos)
        self.servo_samples: list[tuple[int, int]] = []  # (read here, ns; the steering output, us)
        self.progress = progress
        self.keeper = Ratekeeper(profile.period_ns, overrun=Overrun.REBASE)
        self.guard_lines: list[int] = []
        self.results: dict[str, Any] = {}

    # -- the steps -----------------------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        link = self.link
        checks: dict[str, bool] = {}
        with link:
            link.wait_for_controller(STARTUP_TIMEOUT_S)
            if link.view.armed:
                raise LinkError(
                    f"{link.config.url}: the vehicle is armed ({mode_name(link.view.mode)}); hil needs it disarmed"
                )
            self._say("targets while disarmed")
            checks["no_motion_while_disarmed"] = self._drive_for(1.0, self._turn()).fastest() < REST_MPS
            checks["armed"] = self._arm()
            if checks["armed"]:
                self._say("driving a turn")
                checks["drove_as_commanded"] = self._judge_drive()
                self._say("steering steps: command to servo")
                self._servo_latency()
                self._say("silent: the guard must stop it")
                checks["stopped_on_silence"] = self._silence()
                checks["armed_again"] = self._arm()
                if checks["armed_again"]:
                    self._say("driving again")
                    speed, _ = self._drive_for(SETTLE_S, self._turn()).mean_of_last(JUDGE_S / SETTLE_S)
                    checks["drove_after_rearm"] = speed > (1 - SPEED_TOLERANCE) * self.profile.actuation.speed_mps
                    self._say("navrun's safe stop")
                    checks.update(self._safe_stop())
            link.disarm()
            self._poll_until(lambda: not link.view.armed, 2.0)
        return {
            "profile": self.profile.name,
            "port": link.config.url,
            "checks": checks,
            **self.results,
            "guard_stops_ms": self.guard_lines,
            "clock_sync": link.clock_sync.summary(),
            "vehicle": link.vehicle_section(),
            "link": link.counters(),
        }

    def _turn(self) -> DriveCommand:
        """The profile's gentlest turn to the left: the class that asks for the least yaw rate above
        zero, within what any rover's steering gives at the profile's speed (a scooter's smallest
        class is inside its dead band; spherical's largest asks 90 deg/s, which a car-like rover
        cannot turn at 1 m/s)."""
        act = self.profile.actuation

        def asked(steer: float) -> float:
            return yaw_rate_target_dps(self.profile.plant, steer, act.speed_mps)

        turns = [steer for steer in self.profile.steering.classes_deg if asked(steer) > 0]
        return DriveCommand(min(turns, key=asked), act.speed_mps, act.ttl_ms)

    def _arm(self) -> bool:
        self.link.arm()
        armed = self._drive_until(
            lambda: self.link.view.driving, ARM_TIMEOUT_S, DriveCommand(0.0, 0.0, self.profile.actuation.ttl_ms)
        )
        if not armed:
            self._say(f"not armed: {self.link.refusal or 'no reason given'}")
        return armed

    def _judge_drive(self) -> bool:
        command = self._turn()
        samples = self._drive_for(SETTLE_S + JUDGE_S, command)
        speed, yaw_rate = samples.mean_of_last(JUDGE_S / (SETTLE_S + JUDGE_S))
        asked_yaw = yaw_rate_target_dps(self.profile.plant, command.steer_deg, command.speed_mps)
        relative, absolute = YAW_TOLERANCE
        speed_ok = abs(speed - command.speed_mps) <= SPEED_TOLERANCE * command.speed_mps
        yaw_ok = abs(yaw_rate - asked_yaw) <= relative * abs(asked_yaw) + absolute
        self.results["drive"] = {
            "asked": {"speed_mps": command.speed_mps, "yaw_rate_dps": round(asked_yaw, 2)},
            "measured": {"speed_mps": round(speed, 3), "yaw_rate_dps": round(yaw_rate, 2)},
            "tolerance": {"speed": SPEED_TOLERANCE, "yaw_rate": f"{relative:g} x asked + {absolute:g} deg/s"},
        }
        return speed_ok and yaw_ok

    def _servo_latency(self) -> None:
        """Measured, not checked: from a steering step (straight ahead and the gentlest turn in turn,
        STEP_S each) leaving this host to the first steering output that moved arriving back. An
        upper bound: it holds the telemetry's trip back, and the outputs come at SERVO_HZ, so it is
        known to a sample period and the millisecond it is read at."""
        link = self.link
        link.request_stream(mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, SERVO_HZ)
        # Between straight ahead and the gentlest turn: the output moves at once and stays off its
        # limits, where a saturated rate controller would hold it a while whatever it is asked.
        straight, left = replace(self._turn(), steer_deg=0.0), self._turn()
        right = straight
        self._drive_for(STEP_S, straight)
        latencies = []
        for step in range(SERVO_STEPS):
            command = right if step % 2 == 0 else left
            before = self.servo_samples[-1][1] if self.servo_samples else None
            self.servo_samples.clear()
            sent = self._drive_reading_often(STEP_S, command)
            moved = [t for t, out in self.servo_samples if before is not None and abs(out - before) >= SERVO_MOVED_US]
            if moved:
                latencies.append((moved[0] - sent) / MS)
        link.request_stream(mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 25)
        ordered = sorted(latencies)
        self.results["servo_latency_ms"] = {
            "n": len(ordered),
            "steps": SERVO_STEPS,
            "p50": round(statistics.median(ordered), 1) if ordered else None,
            "p99": round(ordered[min(len(ordered) - 1, round(0.99 * (len(ordered) - 1)))], 1) if ordered else None,
            "sample_period_ms": round(1000 / SERVO_HZ, 1),
        }

    def _drive_reading_often(self, seconds: float, command: DriveCommand) -> int:
        """The command at the profile's rate, with the link read every POLL_S between: what comes
        back is timed to the millisecond, not to a tick. Returns when the first target left."""
        link, period = self.link, self.profile.period_ns
        start = time.monotonic_ns()
        end, next_send, first = start + round(seconds * 1e9), start, 0
        while (now := time.monotonic_ns()) < end:
            if now >= next_send:
                link.send(command)
                first = first or link.last_sent_ns
                next_send += period
            link.poll()
            time.sleep(POLL_S)
        return first

    def _on_servos(self, time_usec: int, outputs: tuple[int, ...]) -> None:
        self.servo_samples.append((time.monotonic_ns(), outputs[0]))  # when read here; output 1: steering

    def _silence(self) -> bool:
        link = self.link
        last_target_ns = link.last_sent_ns
        stopped = self._poll_until(lambda: link.view.state is not ControllerState.ARMED, 5.0)
        seen_ms = (time.monotonic_ns() - last_target_ns) / MS
        self._poll_until(lambda: bool(self.guard_lines), 1.0)
        guard_ms = self.guard_lines[-1] if self.guard_lines else None
        by_guard = stopped and link.view.reason is StopReason.TTL_EXPIRED and link.view.mode in STOP_MODES
        self.results["silence"] = {
            "stop_ms": guard_ms,  # the guard's own measure, on the vehicle
            "stop_seen_ms": round(seen_ms, 1),  # and when this host saw it, in the next HEARTBEAT
            "stop_mode": mode_name(link.view.mode),
            "bound_ms": STOP_BOUND_MS,
        }
        self._poll_until(lambda: link.speed_mps < REST_MPS, 10.0)
        return by_guard and guard_ms is not None and guard_ms <= STOP_BOUND_MS

    def _safe_stop(self) -> dict[str, bool]:
        link = self.link
        link.safe_stop(EstopReason.SUPERVISOR)
        self._poll_until(lambda: not link.stop_pending, 2.0)
        acks = link.stop_ack_ms
        bound = self.profile.period_ns / MS + link.round_trip_p50_ms
        # What a loop that misbehaves would send after its stop: none of it may move the rover.
        after = self._drive_for(4.0, self._turn())
        rest = after.speed[-1] if after.speed else math.inf
        self.results["safe_stop"] = {
            "ack_ms": acks[-1] if acks else None,
            "bound_ms": round(bound, 1),
            "sped_up_after_mps": round(after.sped_up(), 3),
            "speed_at_end_mps": round(rest, 3),
        }
        latched = link.view.mode in STOP_MODES
        return {
            "safe_stop_acknowledged_in_time": bool(acks) and acks[-1] <= bound,
            "no_motion_after_safe_stop": latched and rest < REST_MPS and after.sped_up() < MOTION_MPS,
        }

    # -- driving and waiting -------------------------------------------------------------------------
    def _drive_for(self, seconds: float, command: DriveCommand) -> Trace:
        trace = Trace()
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self._tick(command, trace)
        return trace

    def _drive_until(self, done: Callable[[], bool], timeout_s: float, command: DriveCommand) -> bool:
        end = time.monotonic() + timeout_s
        trace = Trace()  # not looked at: arming is judged by done()
        while time.monotonic() < end:
            self._tick(command, trace)
            if done():
                return True
        return False

    def _poll_until(self, done: Callable[[], bool], timeout_s: float) -> bool:
        """Sends nothing, and reads every millisecond, so that what it waits for is timed to that."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            self.link.poll()
            if done():
                return True
            time.sleep(POLL_S)
        return False

    def _tick(self, command: DriveCommand, trace: Trace) -> None:
        self.keeper.wait()
        self.link.send(command)
        self.link.poll()
        trace.add(self.link.speed_mps, self.link.yaw_rate_dps)

    def _on_text(self, text: str) -> None:
        match = GUARD_LINE.search(text)
        if match:
            self.guard_lines.append(int(match.group(1)))

    def _say(self, line: str) -> None:
        if self.progress:
            self.progress(f"hil {self.profile.name} on {self.link.config.url}: {line}")
