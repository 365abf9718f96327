"""Every path of the budget policy, on an injected clock with fake stages. No wall-clock timing."""

import time
from dataclasses import replace

import numpy as np
import pytest

from firmware_bridge.protocol import ControllerState, StopReason
from runtime.actuate import Actuator
from runtime.supervisor import Action, State

from .fakes import MS, PROFILE, FakeCamera, FakeClock, FakeLink, FakeRunner, arm, fake_loop, run


def test_a_healthy_run_drives_at_the_rate_with_no_misses(rig):
    loop, clock, _, runner, link = rig
    start = clock.now
    arm(loop)
    run(loop, 100)
    assert loop.counters.deadline_misses == 0
    assert loop.counters.actions["DRIVE"] == 101
    assert link.sent[-1].steer_deg == 0.0 and link.sent[-1].speed_mps == PROFILE.actuation.speed_mps
    # Absolute deadlines: 102 ticks span exactly 101 periods plus the last tick's work.
    assert clock.now - start == 101 * PROFILE.period_ns + round((runner.infer_ms) * 1e6)
    assert loop.latency.summary_ms("infer")["p50"] == pytest.approx(1.0)


def test_a_stage_over_its_budget_is_counted(rig):
    loop, _, _, runner, _ = rig
    arm(loop)
    runner.infer_ms = 5.0  # budget 4 ms, total still inside 10 ms
    run(loop, 3)
    assert loop.counters.stage_overruns["infer"] == 3
    assert loop.counters.deadline_misses == 0
    assert loop.supervisor.state is State.ARMED


def test_a_tick_past_its_deadline_is_counted(rig):
    loop, _, _, runner, _ = rig
    arm(loop)
    runner.infer_ms = 11.0
    run(loop, 1)
    assert loop.counters.deadline_misses == 1
    assert loop.supervisor.state is State.ARMED  # one miss is not a fault


def test_a_run_of_misses_stops_safely_then_recovers_after_healthy_ticks_and_a_rearm(rig):
    loop, _, _, runner, link = rig
    arm(loop)
    runner.infer_ms = 10.5  # each tick ends past its 10 ms deadline
    run(loop, 4)  # misses seen by the supervisor on the next tick: 3 in a row by the 4th
    assert loop.supervisor.state is State.DEGRADED
    assert link.calls.count("safe_stop") == 1 and loop.supervisor.safe_stops == 1
    run(loop, 1)
    assert loop.supervisor.state is State.FAILSAFE
    runner.infer_ms = 1.0
    link.calls.clear()
    run(loop, 5)  # the miss of the previous tick still counts against the first of these
    assert "arm" not in link.calls
    run(loop, 2)
    assert link.calls.count("arm") == 1
    run(loop, 1)
    assert loop.supervisor.state is State.ARMED
    assert [t[0] for t in loop.supervisor.transitions] == [
        State.ARMED,
        State.DEGRADED,
        State.FAILSAFE,
        State.STARTING,
        State.ARMED,
    ]


def test_a_frame_older_than_the_max_age_is_never_acted_on(rig):
    loop, _, camera, runner, link = rig
    camera.age_ms = 31.0  # a camera lagging past the 30 ms maximum frame age
    run(loop, 2)
    assert runner.calls == 0  # not even inferred
    assert loop.counters.stale_frames_rejected == 2
    assert loop.counters.actions["DRIVE"] == 0 and all(c.speed_mps == 0.0 for c in link.sent)


def test_stale_frames_in_a_row_are_a_fault(rig):
    loop, _, camera, _, link = rig
    arm(loop)
    camera.deliver = False  # the camera stops: the last frame is past 30 ms old from the 3rd tick on
    run(loop, 4)
    assert loop.supervisor.state is State.ARMED  # two stale ticks: holding, not yet a fault
    run(loop, 1)
    assert loop.supervisor.state is State.DEGRADED and link.calls.count("safe_stop") == 1
    assert loop.supervisor.last_fault == "3 consecutive ticks without a fresh frame"


def test_without_a_new_frame_the_last_command_is_repeated_only_while_its_frame_is_young(rig):
    loop, _, camera, runner, link = rig
    arm(loop)
    camera.deliver = False
    calls = runner.calls
    run(loop, 2)  # the last frame is 0.5 + 10 and + 20 ms old: still young enough
    assert runner.calls == calls
    assert loop.counters.actions["DRIVE"] == 3 and link.sent[-1].speed_mps > 0
    run(loop, 1)  # now 30.5 ms old
    assert loop.last_action is Action.HOLD and link.sent[-1].speed_mps == 0.0


def test_a_non_finite_output_stops_at_once(rig):
    loop, _, _, runner, link = rig
    arm(loop)
    runner.nan = True
    run(loop, 1)
    assert loop.supervisor.state is State.DEGRADED
    assert link.calls[-2:] == ["safe_stop", "poll"]
    assert loop.counters.nonfinite_outputs == 1


def test_a_link_fault_stops_and_waits_for_the_link(rig):
    loop, _, _, _, link = rig
    arm(loop)
    link.healthy = False
    run(loop, 1)
    assert loop.supervisor.state is State.DEGRADED
    run(loop, 20)
    assert loop.supervisor.state is State.FAILSAFE and "arm" not in link.calls[-40:]
    link.healthy = True
    run(loop, 5)
    assert link.calls.count("arm") == 2  # the first arming, and the re-arm
    run(loop, 1)
    assert loop.supervisor.state is State.ARMED


def test_the_controller_tripping_by_itself_is_a_fault(rig):
    loop, _, _, _, link = rig
    arm(loop)
    link.controller_state = ControllerState.FAILSAFE
    run(loop, 1)
    assert loop.supervisor.state is State.DEGRADED


def test_a_stop_request_commands_a_safe_stop_once(rig):
    loop, _, _, _, link = rig
    arm(loop)
    loop.stop_requested = True
    run(loop, 3)
    assert loop.supervisor.state is State.STOPPED
    assert link.calls.count("safe_stop") == 1
    assert loop.counters.actions["DRIVE"] == 1


def test_an_overrun_skips_releases_instead_of_bursting_and_still_records_them(rig):
    loop, _, _, runner, _ = rig
    arm(loop)
    runner.infer_ms = 35.0  # three and a half periods
    run(loop, 1)
    runner.infer_ms = 1.0
    before = loop.latency.count("from_release")
    run(loop, 1)
    # Releases at +10 and +20 ms are skipped; the one at +30 runs at once, 5 ms late, not in a burst.
    assert loop.counters.skipped_releases == 2
    assert loop.latency.count("from_release") == before + 3  # this tick plus the 2 it skipped
    assert loop.counters.deadline_misses == 1 + 2


def test_the_median_filter_removes_a_single_spurious_class(rig):
    loop, _, _, runner, link = rig
    arm(loop)
    run(loop, 3)
    runner.cls = 6  # one frame says hard left
    run(loop, 1)
    runner.cls = 3
    run(loop, 2)
    assert all(command.steer_deg == 0.0 for command in link.sent if command.speed_mps > 0)


def test_end_to_end_latency_is_measured_from_capture_and_from_release(rig):
    loop, _, camera, _, _ = rig
    camera.age_ms = 2.0
    arm(loop)
    run(loop, 10)
    e2e = loop.latency.summary_ms("end_to_end")
    release = loop.latency.summary_ms("from_release")
    assert e2e["p50"] == pytest.approx(release["p50"] + 2.0, abs=0.01)


def test_telemetry_is_read_after_the_command_is_sent_and_a_slow_read_makes_the_next_tick_late(rig):
    loop, clock, _, runner, link = rig
    arm(loop)
    link.calls.clear()
    link.clock, link.poll_ms = clock, 4.0
    runner.infer_ms = 8.0  # the command leaves inside the 10 ms deadline; the poll ends 2 ms past it
    run(loop, 1)
    assert link.calls == ["send", "poll"]
    assert loop.counters.deadline_misses == 0
    assert loop.last_tick["telemetry"] == 4 * MS and loop.last_tick["from_release"] == 8 * MS
    link.poll_ms, runner.infer_ms = 0.0, 1.0
    run(loop, 1)
    assert loop.last_tick["wake_up"] == 2 * MS  # the next release found the poll still running
    assert loop.last_tick["from_release"] == 3 * MS


def test_frame_age_is_judged_when_the_command_is_sent_not_when_the_frame_was_read(rig):
    loop, _, camera, runner, link = rig
    camera.age_ms, runner.infer_ms = 29.0, 0.5
    arm(loop)
    runner.infer_ms = 2.0  # a frame young enough when read (max 30 ms), 31 ms old when a command could leave
    run(loop, 1)
    assert runner.calls > 0 and loop.last_action is Action.HOLD and link.sent[-1].speed_mps == 0.0


def test_one_hang_over_miss_limit_periods_is_a_safe_stop(rig):
    loop, _, _, runner, link = rig
    arm(loop)
    runner.infer_ms = 45.0  # one tick that covers four and a half releases
    run(loop, 1)
    runner.infer_ms = 1.0
    run(loop, 1)  # the next tick sees its own late start: 1 miss plus 3 skipped releases
    assert loop.supervisor.state is State.DEGRADED
    assert loop.supervisor.last_fault == "4 consecutive deadline misses"
    assert link.calls.count("safe_stop") == 1


def test_a_hold_ramps_the_steering_to_centre_within_the_slew_limit(rig):
    loop, _, camera, runner, link = rig
    slow = Actuator(PROFILE.steering, replace(PROFILE.actuation, max_steer_rate_dps=500), 0.01)
    loop.decider.actuator = slow  # 5 degrees a tick
    arm(loop)
    runner.cls = 6  # hard left, 90 degrees
    run(loop, 6)
    assert (
        link.sent[-1].steer_deg == 25.0
    )  # slewing up 5 degrees a tick since the median let the class through, at tick 2
    camera.deliver = False  # the camera stops: two ticks repeat the young command, then it holds
    run(loop, 2)
    before = link.sent[-1].steer_deg
    run(loop, 2)
    held = link.sent[-2:]
    assert [c.speed_mps for c in held] == [0.0, 0.0]
    assert [c.steer_deg for c in held] == [before - 5.0, before - 10.0]  # ramped, not snapped


def test_a_safe_stop_leaves_the_steering_centred_as_the_controller_does(rig):
    loop, _, _, runner, link = rig
    arm(loop)
    runner.cls = 6
    run(loop, 3)
    assert link.sent[-1].steer_deg > 0
    runner.nan = True
    run(loop, 1)  # ESTOP: the controller zeroes its outputs at once
    runner.nan = False
    run(loop, 1)
    assert loop.last_action is Action.HOLD and link.sent[-1].steer_deg == 0.0


def _trip_and_recover(loop, runner, ticks=10):
    runner.nan = True
    run(loop, 1)
    runner.nan = False
    run(loop, ticks)


def test_rearming_is_capped_per_window_and_then_it_stays_stopped_saying_why(rig):
    loop, _, _, runner, link = rig
    arm(loop)
    for _ in range(2):  # max_rearms = 2 within 10 s
        _trip_and_recover(loop, runner)
        assert loop.supervisor.state is State.ARMED
    _trip_and_recover(loop, runner, ticks=30)
    assert loop.supervisor.state is State.STOPPED and not loop.supervisor.finished
    assert "2 re-arms within 10 s" in loop.supervisor.stopped_because
    assert "model output not finite" in loop.supervisor.stopped_because
    assert link.calls.count("arm") == 3  # the first arming and the two re-arms, nothing after
    run(loop, 200)
    assert link.calls.count("arm") == 3


def test_rearms_older_than_the_window_do_not_count(rig):
    loop, clock, _, runner, _ = rig
    arm(loop)
    for _ in range(2):
        _trip_and_recover(loop, runner)
    clock.advance_ms(10_000)
    _trip_and_recover(loop, runner)
    assert loop.supervisor.state is State.ARMED


@pytest.mark.parametrize("reason", [StopReason.ESTOP, StopReason.DISARM])
def test_a_stop_navrun_did_not_send_is_never_rearmed(rig, reason):
    loop, _, _, _, link = rig
    arm(loop)
    link.controller_state, link.reason = ControllerState.FAILSAFE, reason  # an e-stop button, an operator
    run(loop, 1)
    assert loop.supervisor.state is State.STOPPED
    assert f"reports {reason.name}, which navrun did not send" in loop.supervisor.stopped_because
    run(loop, 200)
    assert link.calls.count("arm") == 1


def test_the_estop_navrun_sent_itself_is_rearmed_after_a_healthy_run(rig):
    loop, _, _, runner, link = rig
    arm(loop)
    _trip_and_recover(loop, runner)  # navrun's own ESTOP: the controller reports ESTOP
    assert loop.supervisor.state is State.ARMED and link.calls.count("arm") == 2


def test_the_end_of_the_camera_source_stops_the_run(rig):
    loop, _, camera, _, link = rig
    arm(loop)
    camera.deliver = False
    camera.ended = True
    run(loop, 1)
    assert loop.supervisor.state is State.STOPPED and loop.supervisor.finished
    assert loop.supervisor.stopped_because == "the camera source ended"
    assert link.calls.count("safe_stop") == 1


def test_a_frame_of_the_wrong_shape_or_dtype_is_never_acted_on_and_says_why(rig):
    loop, _, camera, runner, link = rig
    arm(loop)
    calls = runner.calls
    camera.pixels = np.zeros((4, 4), np.uint8)  # one channel where the profile says three
    run(loop, 1)
    assert loop.counters.malformed_frames == 1 and runner.calls == calls
    said = "the camera delivers 4x4 uint8 frames, and the profile's camera section says 4x4x3 uint8"
    assert loop.frame_fault.startswith(said)
    camera.pixels = np.zeros((4, 4, 3), np.float32)
    run(loop, 4)  # the last good frame ages past 30 ms, then miss_limit (3) ticks without a fresh one
    assert loop.counters.malformed_frames == 5 and runner.calls == calls
    assert loop.supervisor.state is State.DEGRADED and link.calls[-2:] == ["safe_stop", "poll"]
    assert "without a fresh frame" in loop.supervisor.last_fault


def test_a_frame_that_is_not_newer_than_the_last_is_a_repeat_never_acted_on(rig):
    loop, clock, camera, runner, link = rig
    arm(loop)
    calls = runner.calls
    camera.frozen_at_ns = clock.now  # from now on the driver hands out the same capture time
    run(loop, 6)  # the first is new; it ages past 30 ms by the 4th tick, and 3 stale ticks are a fault
    assert loop.counters.repeated_frames == 5 and runner.calls == calls + 1
    assert loop.frame_fault == "the camera delivers the same frame again (its capture time does not advance)"
    assert loop.supervisor.state is State.DEGRADED and link.calls.count("safe_stop") == 1


def test_injected_model_faults_are_nan_then_inf_and_each_stops_the_drive(rig):
    from firmware_bridge.faults import Window
    from runtime.faults.inject import Clock, Injection

    loop, _, _, runner, link = rig
    arm(loop)
    # Injection windows run on the real monotonic clock, as the harness's controller does.
    window = (Window(0.0, 600.0),)
    _, loop.decider.runner = Injection(nonfinite=window, clock=Clock(time.monotonic_ns())).wrap(loop.camera, runner)
    seen = []
    for _ in range(2):
        logits = loop.runner.run(np.zeros((1, 3, 4, 4), np.float32))
        seen.append(float(logits[0, 0]))
    assert np.isnan(seen[0]) and seen[1] == np.inf
    run(loop, 1)
    assert loop.counters.nonfinite_outputs == 1 and link.calls.count("safe_stop") == 1


def test_recurrent_state_is_reset_on_every_safe_stop_rearm_and_non_finite_output(rig):
    loop, _, _, runner, link = rig
    run(loop, 1)  # STARTING: ARM
    assert link.calls[0] == "arm" and runner.resets == 1
    run(loop, 1)
    assert loop.supervisor.state is State.ARMED
    runner.nan = True
    run(loop, 1)  # non-finite: the output's own reset, then the safe stop's
    assert loop.counters.nonfinite_outputs == 1 and runner.resets == 3
    runner.nan = False
    run(loop, 5)  # the supervisor's recover_ticks, then the re-arm
    assert link.calls.count("arm") == 2 and runner.resets == 4


def test_the_filtered_class_is_fed_back_and_a_fault_forgets_it(rig):
    loop, _, _, runner, _ = rig
    arm(loop)
    runner.cls = 5
    run(loop, 3)
    # Medians of (3, 3, 5), (3, 5, 5), (5, 5, 5): the class the model sees next is the filtered one.
    assert runner.fed_back[-3:] == [3, 5, 5]
    fed, resets = len(runner.fed_back), runner.resets
    runner.nan = True
    run(loop, 1)
    assert len(runner.fed_back) == fed and runner.resets > resets  # nothing fed back from a NaN tick


def held_world_rig():
    """The loop as a lockstep world runs it: the world's clock moves only while the loop sleeps,
    and what the loop computes passes on a second clock, the tick clock."""
    world, tick = FakeClock(), FakeClock(start_ns=0)
    camera, runner, link = FakeCamera(world), FakeRunner(tick), FakeLink()
    return fake_loop(world, camera, runner, link, tick_clock=tick), world, tick, camera, runner, link


def test_on_a_held_world_clock_latencies_and_misses_are_measured_on_the_tick_clock():
    loop, world, _, _, runner, _ = held_world_rig()
    start = world.now
    arm(loop)
    runner.infer_ms = 3.0
    run(loop, 10)
    assert world.now - start == 11 * PROFILE.period_ns  # computing took none of the world's time
    assert loop.latency.summary_ms("infer")["p50"] == pytest.approx(3.0)
    assert loop.last_tick["from_release"] == 3 * MS and loop.counters.deadline_misses == 0
    runner.infer_ms = 11.0
    run(loop, 1)
    assert loop.counters.deadline_misses == 1  # the world stood still; the command still left late


def test_on_a_held_world_clock_the_tick_decides_on_the_worlds_time_so_load_changes_nothing():
    """A run in lockstep must repeat on a loaded machine: neither a slow tick's misses nor its
    frame's age in real time may change what it does. Both are still reported."""
    loop, _, _, camera, runner, link = held_world_rig()
    camera.age_ms, runner.infer_ms = 29.0, 0.5
    arm(loop)
    runner.infer_ms = 12.0  # 29 ms old when read (max 30 ms), 41 ms old in real time when sent
    run(loop, 2 * PROFILE.deadline.miss_limit)
    assert loop.counters.deadline_misses == 2 * PROFILE.deadline.miss_limit  # measured, and reported
    assert loop.supervisor.state is State.ARMED and loop.last_action is Action.DRIVE
    assert link.sent[-1].speed_mps > 0.0
