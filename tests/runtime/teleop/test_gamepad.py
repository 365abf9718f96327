"""The gamepad path: evdev's own events through PadState to the operator's Intent, and `navrun teleop`
driving the simulated world from a recorded pad, the dead man's switch let go 20 times."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from evdev import InputEvent, ecodes

from profiles.schema import Teleop
from runtime.teleop.gamepad import AxisRange, PadState, ReplaySource, layout_for
from runtime.teleop.operator import Intent
from tests.runtime.teleop.pad_recordings import ARMED_BY_S, XPAD_360, PadScript, dead_man_trials

NAVRUN = str(Path(sys.executable).with_name("navrun"))
RANGES = {name: AxisRange(*values) for name, values in XPAD_360.items()}


def event(kind: str, code: str, value: int) -> InputEvent:
    return InputEvent(0, 0, ecodes.ecodes[kind], ecodes.ecodes[code], value)


def pad(teleop: Teleop | None = None) -> PadState:
    return PadState(layout_for(teleop or Teleop()), RANGES)


def feed(state: PadState, *changes: tuple[str, str, int]) -> Intent:
    for change in changes:
        state.feed(event(*change))
    state.feed(event("EV_SYN", "SYN_REPORT", 0))
    return state.intent


def test_the_standard_layout_steers_on_the_left_stick_and_drives_on_the_right_trigger():
    state = pad()
    intent = feed(state, ("EV_KEY", "BTN_TL", 1), ("EV_ABS", "ABS_X", 32767), ("EV_ABS", "ABS_RZ", 255))
    assert intent.held and intent.throttle == 1.0
    assert intent.steer == pytest.approx(-1.0, abs=1e-4)  # the stick pushed right turns right: negative
    intent = feed(state, ("EV_ABS", "ABS_X", -16384), ("EV_ABS", "ABS_RZ", 0))
    assert intent.steer == pytest.approx(0.5, abs=1e-3) and intent.throttle == 0.0
    assert not feed(state, ("EV_KEY", "BTN_TL", 0)).held


def test_a_change_counts_only_once_its_report_ends():
    state = pad()
    state.feed(event("EV_KEY", "BTN_TL", 1))
    assert not state.intent.held
    state.feed(event("EV_SYN", "SYN_REPORT", 0))
    assert state.intent.held


def test_the_centre_dead_zone_reads_zero():
    state = pad()
    assert feed(state, ("EV_ABS", "ABS_X", 120)).steer == 0.0
    assert feed(state, ("EV_ABS", "ABS_X", -129)).steer != 0.0


def test_lost_events_let_go_of_the_switch_until_a_whole_report():
    state = pad()
    assert feed(state, ("EV_KEY", "BTN_TL", 1), ("EV_ABS", "ABS_RZ", 200)).held
    state.feed(event("EV_SYN", "SYN_DROPPED", 0))
    assert state.intent == Intent()
    feed(state, ("EV_ABS", "ABS_RZ", 210))  # the report that ends the drop is not whole
    assert not state.intent.held
    state.resync({ecodes.ecodes["ABS_RZ"]: 220}, [ecodes.ecodes["BTN_TL"]])
    assert state.intent.held and state.intent.throttle == pytest.approx(220 / 255)


def test_arm_and_stop_count_presses_not_autorepeat():
    state = pad()
    feed(state, ("EV_KEY", "BTN_START", 1))
    feed(state, ("EV_KEY", "BTN_START", 2))
    feed(state, ("EV_KEY", "BTN_START", 0))
    feed(state, ("EV_KEY", "BTN_SELECT", 1))
    assert (state.arm_presses, state.stop_presses) == (1, 1)


def test_a_control_replaced_in_the_profile_and_a_reversed_axis():
    state = pad(Teleop(gamepad="sticks", deadman_button="BTN_TR"))
    intent = feed(state, ("EV_KEY", "BTN_TR", 1), ("EV_ABS", "ABS_Y", -32768), ("EV_ABS", "ABS_RX", 32767))
    assert intent.held and intent.throttle == 1.0 and intent.steer == pytest.approx(-1.0, abs=1e-4)


@pytest.mark.parametrize(
    ("teleop", "says"),
    [
        (Teleop(deadman_button="BTN_NOPE"), "teleop.deadman_button 'BTN_NOPE': not an evdev BTN_ or KEY_ code name"),
        (Teleop(steer_axis="BTN_TL"), "teleop.steer_axis 'BTN_TL': not an evdev ABS_ code name"),
        (Teleop(strafe_axis="ABS_HAT0X"), "teleop.strafe_axis ABS_HAT0X: the pad has no such axis"),
    ],
)
def test_a_control_the_pad_cannot_have_is_refused_in_one_line(teleop, says):
    with pytest.raises(ValueError, match=says):
        pad(teleop)


def test_a_recording_that_is_not_one_is_refused_in_one_line(tmp_path):
    bad = tmp_path / "pad.jsonl"
    bad.write_text('{"device": "x"}\n')
    with pytest.raises(ValueError, match=r"--gamepad replay:.*pad.jsonl: not a recorded pad"):
        ReplaySource(bad)


def teleop(tmp_path: Path, script: PadScript, *extra: str) -> tuple[subprocess.CompletedProcess[str], dict]:
    recording = script.write(tmp_path / "pad.jsonl")
    report = tmp_path / "run.json"
    command = [NAVRUN, "teleop", "--profile", "scooter", "--sim", "--gamepad", f"replay:{recording}", "--quiet"]
    result = subprocess.run([*command, "--report", str(report), *extra], capture_output=True, text=True, timeout=120)
    return result, json.loads(report.read_text()) if report.exists() else {}


def test_the_dead_man_switch_let_go_20_times_asks_for_a_stop_each_time(tmp_path):
    script = dead_man_trials(20, hold_s=0.4, rest_s=0.5)  # its last event at 21 s
    result, report = teleop(tmp_path, script, "--duration", "22.5")
    assert result.returncode == 0, result.stderr
    hand = report["teleop"]
    # Each trial's let-go brought the robot to rest; a reader thread starved on a loaded machine can add a
    # silent one of its own mid-trial (test_operator.py has the switch's logic on an injected clock).
    assert hand["at_rest"] >= 20 and hand["let_gos"] >= 20
    assert hand["gamepad"]["error"] == "the recording ended"
    assert report["supervisor"]["transitions"][0] == ["ARMED", "controller armed"]
    assert report["sim"]["distance_m"] > 1.0 and report["sim"]["collisions"] == 0


def test_a_pad_gone_while_its_switch_is_held_lets_go(tmp_path):
    held = (("EV_KEY", "BTN_TL", 1), ("EV_ABS", "ABS_RZ", 255))
    script = PadScript().press(0.5, "BTN_START").at(0.5 + ARMED_BY_S, *held)
    result, report = teleop(tmp_path, script.at(4.5, ("EV_ABS", "ABS_X", 0)), "--duration", "6")
    assert result.returncode == 0, result.stderr
    assert "the recording ended; its dead man's switch is let go" in result.stderr
    assert report["teleop"]["let_gos"] >= 1 and report["teleop"]["at_rest"] >= 1  # and it came to rest


def test_nothing_arms_until_the_operator_presses_arm(tmp_path):
    script = PadScript().at(0.5, ("EV_KEY", "BTN_TL", 1), ("EV_ABS", "ABS_RZ", 255)).at(3.5, ("EV_ABS", "ABS_Y", 0))
    result, report = teleop(tmp_path, script, "--duration", "3")
    assert result.returncode == 0, result.stderr
    assert report["supervisor"]["transitions"] == []
    assert report["link"]["counters"]["arm_requests"] == 0
    assert report["sim"]["distance_m"] < 0.01


@pytest.mark.parametrize(
    ("extra", "says"),
    [
        ((), "navrun teleop needs an input to drive by: --web PORT (the page), or --gamepad auto"),
        (("--gamepad", "replay:/nowhere.jsonl"), "--gamepad replay:/nowhere.jsonl: not a recorded pad"),
        (("--gamepad", "auto", "--lockstep"), "--lockstep: a person drives in real time"),
        (("--web", "0", "--sim-operator", "--profile", "goal"), "a room (world.kind room) has none"),
    ],
)
def test_teleop_without_a_usable_input_exits_2_in_one_line(extra, says):
    result = subprocess.run(
        [NAVRUN, "teleop", "--profile", "scooter", "--sim", *extra], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 2
    assert says in result.stderr and len(result.stderr.strip().splitlines()) == 1, result.stderr
