"""`navrun soak`: its fault plan, and a short soak end to end."""

import itertools
import json
import random
import subprocess

import pytest

from runtime.faults.soak import LINK_FAULTS, RECOVERY_S, Fault, injection, link_spec, parse_duration, plan

from .test_drive import NAVRUN


def test_the_plan_is_one_fault_at_a_time_inside_the_run_and_the_same_for_a_seed():
    faults = plan(random.Random(4), 600, 30)
    assert faults == plan(random.Random(4), 600, 30) and faults != plan(random.Random(5), 600, 30)
    starts = [f.t_s for f in faults]
    assert starts == sorted(starts) and starts[0] > 5 and starts[-1] <= 590
    assert all(b - a >= 15 for a, b in itertools.pairwise(starts))  # half the mean gap at least
    assert 12 <= len(faults) <= 40


def test_the_next_fault_waits_until_the_one_before_has_had_time_to_recover():
    # Faults every 5 s are drawn 2.5 to 7.5 s apart: seed 2 drew a disconnect (1 s) and a fault
    # 2.96 s after it, before the reconnect and re-arm could be seen.
    faults = plan(random.Random(2), 600, 5)
    assert all(b.t_s - (a.t_s + a.duration_s) >= RECOVERY_S - 1e-3 for a, b in itertools.pairwise(faults))


def test_link_faults_go_to_the_controller_and_loop_faults_to_the_injection():
    faults = [Fault("disconnect", 10.0, 1.0), Fault("trip", 20.0, 0.0), Fault("nonfinite", 30.0, 0.2)]
    spec = link_spec(faults)
    assert "disconnect=10.0+1.0" in spec and "trip=20.0" in spec and "nonfinite" not in spec
    injected = injection(faults, 10.0)
    assert [(w.start_s, w.duration_s) for w in injected.nonfinite] == [(30.0, 0.2)]
    assert not injected.frozen and "disconnect" in LINK_FAULTS


@pytest.mark.parametrize(("text", "seconds"), [("90", 90), ("90s", 90), ("30m", 1800), ("1.5h", 5400)])
def test_durations(text, seconds):
    assert parse_duration(text) == seconds


@pytest.mark.parametrize("text", ["", "0", "-5m", "ten", "5d"])
def test_a_bad_duration_is_one_line(text):
    with pytest.raises(ValueError, match="expected a positive number of seconds"):
        parse_duration(text)


def test_a_soak_too_short_to_hold_a_fault_is_one_line_and_exit_2():
    result = subprocess.run(
        [NAVRUN, "soak", "--duration", "20s", "--fault-every", "5"],
        capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL,
    )  # fmt: skip
    assert result.returncode == 2
    assert result.stderr.strip() == (
        "navrun soak: --duration 20s holds no fault at one every ~5 s (faults start 5 s in and end 10 s before"
        " the end): make it longer"
    )


def test_a_short_soak_recovers_from_every_fault_and_forges_nothing(tmp_path):
    report_path = tmp_path / "soak.json"
    result = subprocess.run(
        [NAVRUN, "soak", "--duration", "26s", "--fault-every", "5", "--seed", "10", "--report", str(report_path)],
        capture_output=True,
        text=True,
        timeout=300,
        stdin=subprocess.DEVNULL,
    )
    report = json.loads(report_path.read_text())
    assert result.returncode == 0, (report["checks"], report["faults"], result.stdout)
    assert len(report["faults"]) >= 2 and all(f["recovered"] for f in report["faults"])
    assert report["safety"]["forged_commands"] == 0 and report["safety"]["stale_applies"] == 0
    assert report["safety"]["commands_applied"] > 1000 and len(report["rss_samples"]) >= 5
    assert "ok   no_forged_commands" in result.stdout
    # 26 s is too short to measure RSS growth: it says so, and does not claim a check it did not make.
    assert report["rss"]["navrun"]["growth_mb"] is None and "rss" not in " ".join(report["checks"])
    assert "RSS growth not measured" in result.stdout


def test_rss_growth_is_measured_from_two_minutes_in_and_only_over_a_minute_or_more():
    from runtime.faults.soak import _growth

    # navrun grows 1 MB in its first two minutes (arenas, the first summary), then 0.5 MB in 28.
    samples = [(t, 100.0 + min(t, 120) / 120 + max(0, t - 120) / 1680 * 0.5, 16.0) for t in range(0, 1805, 5)]
    navrun = _growth(samples, 1)
    assert navrun["at_start_mb"] == 100.0 and navrun["settled_mb"] == 101.0
    assert navrun["growth_mb"] == 0.5 and navrun["kb_per_min"] == round(1024 * 0.5 / 28, 1)
    assert _growth(samples, 2)["growth_mb"] == 0.0
    assert _growth(samples[:36], 1)["growth_mb"] is None  # 3 minutes in all: 55 s after the settling
