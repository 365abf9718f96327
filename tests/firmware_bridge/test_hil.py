"""Hardware-in-the-loop: a real MotorLink against the simulated controller process over a real pty."""

import math
import re

import pytest

from firmware_bridge.errors import SimulatorError
from firmware_bridge.faults import parse_fault_spec
from firmware_bridge.hil import run_hil
from firmware_bridge.hil_checks import STOP_LATENCY_LIMIT_MS


def hil(profile: str, spec: str, duration: float, seed: int = 0, firmware: str = "python") -> dict:
    report = run_hil(profile, parse_fault_spec(spec), duration, seed, firmware=firmware)
    failed = [name for name, ok in report["checks"].items() if not ok]
    assert report["ok"], f"failed checks {failed}: {report}"
    assert report["forged_commands"] == 0
    assert all(t["latency_ms"] <= STOP_LATENCY_LIMIT_MS for t in report["stop_trials"])
    return report


@pytest.mark.parametrize("profile", ["spherical", "scooter"])
def test_clean_link_drives(profile):
    report = hil(profile, "", 2.0)
    assert report["commands_applied"] > 0
    # A trip needs the host or the simulator to stall for a command's whole life, its ttl less the
    # clock estimate's error. A loaded machine can stall that long; a trip while a command read in
    # time was still alive would be the link's doing.
    assert report["unexplained_trips"] == 0
    assert report["crc_errors"] == 0
    # Only the 0.5 s arming stream is sent and not acted on, give or take 3 ticks of phase, and
    # what the controller refused (late, or while tripped). A stall stales what was queued during
    # it (flushed by the link, or refused as late); a stall-explained trip (above) costs another
    # arming stream. With both cores busy, stalls of 47 to 205 ms did each.
    period_ms = 1000 / report["rate_hz"]
    not_acted_on = report["commands_sent"] - report["commands_applied"]
    refused = report["late_rejected"] + report["link"]["controller_rejected"]
    staled = sum(math.ceil(stall / period_ms) + 1 for stall in report["stalls_ms"])
    assert not_acted_on <= (1 + report["failsafe_trips"]) * (report["rate_hz"] * 0.5 + 3) + refused + staled
    # Over a pty the best round trip is the host's poll phase (under one period) plus the simulator's
    # 1 ms tick and 1 ms of rounding; 10 ms of margin for a loaded machine.
    assert report["clock_sync"]["round_trip_ms"] <= period_ms + 10


def test_reconnects_after_a_disconnect():
    report = hil("scooter", "disconnect=1+0.5", 3.5)
    assert report["reconnects"] >= 1
    assert report["failsafe_trips"] >= 1  # the controller stopped while unplugged
    assert report["checks"]["drove_after_last_fault"]


def test_rearms_after_a_controller_reset():
    report = hil("spherical", "reset=1", 3.0)
    assert report["controller_resets"] == 1
    assert report["arm_calls"] >= 2
    assert report["checks"]["drove_after_last_fault"]


def test_host_silence_stops_the_plant_in_time():
    report = hil("spherical", "host_stall=1.2+0.5", 3.0)
    assert report["checks"]["host_stall_stopped_the_plant"]
    # At 1.2 s, or later if a loaded machine had the controller not yet ARMED then.
    [began] = report["host_stalls_s"]
    assert began >= 1.2
    stall_stops = [t for t in report["stop_trials"] if began <= t["t_s"] <= began + STOP_LATENCY_LIMIT_MS / 1000]
    assert len(stall_stops) == 1
    # The spherical TTL is 50 ms, so the stop comes well inside the 220 ms bound; the 20 ms margin is
    # for the simulator's 1 ms tick running late on a loaded machine.
    assert stall_stops[0]["latency_ms"] <= 50 + 20


def test_a_stalled_controller_never_acts_on_the_backlog():
    report = hil("spherical", "stall=1.2+0.5", 3.5)
    assert report["failsafe_trips"] >= 1
    assert report["stale_applies"] == 0
    assert report["link"]["stale_flushes"] >= 1  # the host dropped commands instead of queueing them
    assert report["checks"]["drove_after_last_fault"]


def test_noisy_line_forges_nothing():
    report = hil("spherical", "flip=0.01,drop=0.01,garbage=0.02", 3.0, seed=3)
    assert report["crc_errors"] > 0
    assert report["link"]["rx_frames"] > 0
    assert report["commands_applied"] > 0


def test_added_latency_within_the_ttl_is_tolerated():
    report = hil("scooter", "latency=30", 2.5)
    assert report["unexplained_trips"] == 0
    assert report["commands_applied"] > 0


def test_latency_inside_the_spherical_ttl_still_drives():
    # 20 ms each way leaves a 50 ms command about 30 ms at the controller: three 10 ms periods. A
    # process stalled for that long on a loaded machine does get commands refused, rightly; the check
    # is that each refused one had been held longer than its ttl less the clock estimate's error.
    report = hil("spherical", "latency=20", 3.0)
    assert report["stale_applies"] == 0
    assert report["checks"]["late_refusals_were_held_past_their_life"]
    assert report["checks"]["drove_after_last_fault"]


def test_latency_beyond_the_ttl_is_refused_as_late_and_explained():
    report = hil("spherical", "latency=80", 3.0)
    assert report["commands_applied"] == 0 and report["stale_applies"] == 0
    assert report["late_rejected"] > 0
    assert re.fullmatch(r"link latency ~8\d ms exceeds ttl 50 ms", report["late_cause"])


def test_jitter_and_a_burst_never_get_a_late_command_acted_on():
    report = hil("scooter", "jitter=150,burst=1.5+0.5", 3.5)
    assert report["stale_applies"] == 0
    assert report["late_rejected"] > 0  # the commands the burst held past their expiry
    assert not report["drive_expected"]  # 150 ms of jitter can outlast 200 ms less one 62.5 ms period


def test_the_c_firmware_holds_under_the_whole_fault_mix():
    """The C library on the pty, with the simulator's plant and fault hooks: every check passes."""
    # Lighter noise than `navrun hil`'s 10 s done-when run. The seeded noise breaks three DRIVEs in a
    # row during the re-arm after the reset, so it arms again at about 2.45 s and drives from about
    # 3.0 s; the host stall is due half a second after that, and waits for ARMED if it is later.
    spec = "flip=0.002,drop=0.002,garbage=0.01,disconnect=0.8+0.4,reset=2,host_stall=3.5+0.5"
    report = hil("scooter", spec, 6.0, firmware="c")
    assert report["firmware"] == "c"
    assert report["stale_applies"] == 0
    assert report["controller_resets"] == 1 and report["reconnects"] >= 1
    assert any(t["t_s"] > 3.4 and t["reason"] == "TTL_EXPIRED" for t in report["stop_trials"])  # the host stall
    assert report["checks"]["host_stall_stopped_the_plant"]
    assert report["commands_applied"] > 0


def test_the_c_firmware_without_a_compiler_is_one_error_line(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "no-such-compiler")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))  # no library built before
    with pytest.raises(SimulatorError, match=r"needs a C compiler, and CC=no-such-compiler is not on PATH$"):
        run_hil("scooter", parse_fault_spec(""), 1.0, firmware="c")
