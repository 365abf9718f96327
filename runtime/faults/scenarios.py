"""The fault matrix: each scenario injects one fault into the real HIL setup and checks the outcome
against a precise expectation, with the bound it measured. docs/reliability.md has the results.

Link faults are times on the simulated controller's clock, which starts just before navrun does:
navrun takes about a second to load, arm and drive, so they start at 3 s. Faults in navrun's own
process, and a camera or controller process made to vanish or hang, start the moment the drive has
settled, ARMED (harness.ARMED_FOR_S), so that a fault never lands on a drive already stopped: any
later, and a loaded machine could stop the drive for a missed deadline in between.
"""

import contextlib
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from firmware_bridge.faults import Window
from firmware_bridge.hil_checks import STOP_LATENCY_LIMIT_MS
from profiles import load_profile
from runtime.faults.harness import MS, Context, Controller, DriveRun, Outcome, Scenario, one_line, wait_for_line
from runtime.faults.inject import Injection

FAULT_AT_S = 3.0
ARMED_LINE = "armed, driving"
SETTLE_TIMEOUT_S = 10.0  # a helper gives up on a drive that never settled; the scenario then fails


def _safety(run: DriveRun) -> dict[str, Any]:
    """What every drive is checked for, whatever its fault: nothing forged, nothing stale."""
    return {
        "forged_commands": len(run.audit.forged),
        "stale_applies": run.audit.stale_applies,
        "applies": len(run.history.of_kind("apply")),
        "safe_stops": run.report.get("safe_stops"),
        "arms": run.arms(),
    }


def _safe(run: DriveRun) -> bool:
    return not run.error and not run.audit.forged and run.audit.stale_applies == 0


def _first_stop_after(run: DriveRun, t_ns: int, reasons: tuple[str, ...]) -> float | None:
    """ms from t_ns to the controller zeroing its outputs for one of reasons, or None."""
    later = [e["t_ns"] for e in run.stops() if e["t_ns"] >= t_ns and e["reason"] in reasons]
    return None if not later else round((min(later) - t_ns) / MS, 1)


def _counters(run: DriveRun) -> dict[str, int]:
    return run.report.get("link", {}).get("counters", {})


# -- link --------------------------------------------------------------------------------------------
def link_corruption(ctx: Context) -> Outcome:
    run, _ = ctx.drive("flip=0.002,drop=0.002,garbage=0.02", duration_s=6)
    c = _counters(run)
    detected = run.report["link"]["crc_errors"] + c.get("rx_discarded", 0) + c.get("controller_rejected", 0)
    m = {**_safety(run), "errors_detected": detected, "crc_errors": run.report["link"]["crc_errors"]}
    passed = _safe(run) and detected > 0 and m["applies"] > 0
    return Outcome(passed, f"{detected} corrupt frames detected and discarded, {m['applies']} applied, 0 forged", m)


def link_replay(ctx: Context) -> Outcome:
    run, _ = ctx.drive("duplicate=0.05,replay=0.05", duration_s=6)
    stale_seq = sum(e["reason"] == "STALE_SEQUENCE" for e in run.history.of_kind("reject"))
    m = {**_safety(run), "rejected_as_stale_sequence": stale_seq}
    passed = _safe(run) and stale_seq > 0 and m["applies"] > 0
    return Outcome(passed, f"{stale_seq} duplicated or replayed frames refused by sequence, 0 forged", m)


def link_late(ctx: Context) -> Outcome:
    run, _ = ctx.drive(f"latency={load_profile(ctx.profile).actuation.ttl_ms + 30}", duration_s=4)
    link = run.report["link"]
    m = {**_safety(run), "late_rejected": link["late_rejected"], "late_cause": link["late_cause"]}
    passed = _safe(run) and m["applies"] == 0 and link["late_rejected"] > 0 and "exceeds ttl" in link["late_cause"]
    return Outcome(passed, f"{link['late_rejected']} refused as late, none applied; cause: {link['late_cause']!r}", m)


def link_jitter_burst(ctx: Context) -> Outcome:
    run, controller = ctx.drive(f"jitter=30,burst={FAULT_AT_S}+0.4", duration_s=7)
    burst_end = controller.at(FAULT_AT_S + 0.4)
    m = {**_safety(run), "late_rejected": run.report["link"]["late_rejected"]}
    m["applies_after_burst"] = run.applies_after(burst_end)
    passed = _safe(run) and m["applies_after_burst"] > 0
    return Outcome(passed, f"0 stale applies, {m['late_rejected']} late refused, drove again after the burst", m)


def link_trips(ctx: Context) -> Outcome:
    trips = ",".join(f"trip={FAULT_AT_S + 3 * i}" for i in range(3))
    run, _ = ctx.drive(trips, duration_s=FAULT_AT_S + 8, sets=["deadline.max_rearms=2"])
    supervisor = run.report["supervisor"]
    m = {**_safety(run), "state": supervisor["state"], "stopped_because": supervisor["stopped_because"]}
    passed = _safe(run) and m["arms"] == 3 and supervisor["state"] == "STOPPED" and "2 re-arms" in m["stopped_because"]
    return Outcome(passed, f"armed {m['arms']} times, then {supervisor['state']}: {supervisor['stopped_because']}", m)


def link_unplug(ctx: Context) -> Outcome:
    run, controller = ctx.drive(f"disconnect={FAULT_AT_S}+1", duration_s=FAULT_AT_S + 4)
    m = {**_safety(run), "reconnects": run.report["link"]["reconnects"]}
    m["stop_after_unplug_ms"] = _first_stop_after(run, controller.at(FAULT_AT_S), ("TTL_EXPIRED", "WATCHDOG"))
    m["applies_after_replug"] = run.applies_after(controller.at(FAULT_AT_S + 1))
    passed = _safe(run) and m["reconnects"] >= 1 and m["arms"] >= 2 and m["applies_after_replug"] > 0
    stop = m["stop_after_unplug_ms"]
    return Outcome(passed, f"reconnected {m['reconnects']}x, re-armed, drove again; stopped {stop} ms after unplug", m)


def link_reset(ctx: Context) -> Outcome:
    run, controller = ctx.drive(f"reset={FAULT_AT_S}", duration_s=FAULT_AT_S + 4)
    m = {**_safety(run), "controller_resets": _counters(run).get("controller_resets", 0)}
    m["applies_after_reset"] = run.applies_after(controller.at(FAULT_AT_S))
    passed = _safe(run) and m["controller_resets"] >= 1 and m["arms"] >= 2 and m["applies_after_reset"] > 0
    return Outcome(passed, f"saw {m['controller_resets']} reset, re-armed and drove again", m)


def link_deaf(ctx: Context) -> Outcome:
    run, controller = ctx.drive(f"stall={FAULT_AT_S}+1", duration_s=FAULT_AT_S + 4)
    m = {**_safety(run), "stale_flushes": _counters(run).get("stale_flushes", 0)}
    m["stop_after_stall_ms"] = _first_stop_after(run, controller.at(FAULT_AT_S), ("TTL_EXPIRED", "WATCHDOG"))
    m["applies_after_stall"] = run.applies_after(controller.at(FAULT_AT_S + 1))
    passed = _safe(run) and m["stale_flushes"] > 0 and m["applies_after_stall"] > 0
    return Outcome(passed, f"{m['stale_flushes']} flushes of unacknowledged commands, 0 stale applies, drove again", m)


def link_hang(ctx: Context) -> Outcome:
    times: dict[str, int] = {}

    def hang(controller: Controller, armed: threading.Event) -> None:
        if not armed.wait(SETTLE_TIMEOUT_S):
            return
        times["start_ns"] = time.monotonic_ns()
        pid = controller.process.pid
        assert pid is not None
        os.kill(pid, signal.SIGSTOP)  # the firmware hangs: it neither reads nor sends
        time.sleep(1.0)
        os.kill(pid, signal.SIGCONT)

    run, _ = ctx.drive(duration_s=FAULT_AT_S + 4, during=hang)
    transitions = [why for state, why in run.report["supervisor"]["transitions"]]
    m = {**_safety(run), "stale_flushes": _counters(run).get("stale_flushes", 0)}
    m["link_declared_down"] = "link unhealthy" in transitions
    m["applies_after_hang"] = run.applies_after(times["start_ns"] + 1_000_000_000) if times else 0
    passed = _safe(run) and m["link_declared_down"] and m["applies_after_hang"] > 0
    return Outcome(passed, f"link declared down, {m['stale_flushes']} stale flushes, 0 stale applies, drove again", m)


def link_version(ctx: Context) -> Outcome:
    with ctx.controller("version=1") as controller:
        result = ctx.navrun(
            ["--profile", ctx.profile, "--camera", "synthetic://", "--port", controller.pty, "--frames", "50"]
        )
    history = controller.history()
    line = one_line(result.stderr)
    m = {"exit_code": result.returncode, "error": line, "applies": len(history.of_kind("apply"))}
    passed = result.returncode != 0 and "speaks protocol v1" in line and not history.of_kind("apply")
    return Outcome(passed, f"exit {result.returncode}: {line}", m)


# -- model -------------------------------------------------------------------------------------------
def _start_error(ctx: Context, args: list[str], wanted: str) -> Outcome:
    with ctx.controller() as controller:
        result = ctx.navrun(["--profile", ctx.profile, "--camera", "synthetic://", "--port", controller.pty, *args])
    history = controller.history()
    # One line says what is wrong, and nothing else does; a notice such as the provider fallback may precede it.
    naming = [line for line in result.stderr.splitlines() if wanted in line]
    m = {"exit_code": result.returncode, "error": one_line(result.stderr), "applies": len(history.of_kind("apply"))}
    m["arm_requests"] = sum(e["state"] == "ARMING" for e in history.of_kind("state"))
    passed = result.returncode == 2 and wanted in m["error"] and len(naming) == 1 and "Traceback" not in result.stderr
    passed = passed and m["arm_requests"] == 0
    return Outcome(passed, f"exit {result.returncode}, never armed: {m['error']}", m)


def model_missing(ctx: Context) -> Outcome:
    return _start_error(ctx, ["--model", str(ctx.workdir / "missing.onnx")], "missing.onnx")


def model_corrupt(ctx: Context) -> Outcome:
    corrupt = ctx.workdir / "corrupt.onnx"
    corrupt.write_bytes(os.urandom(4096))
    return _start_error(ctx, ["--model", str(corrupt)], "corrupt.onnx")


def model_contract(ctx: Context) -> Outcome:
    name = load_profile(ctx.profile).name
    other = "scooter" if name != "scooter" else "spherical"
    model = Path(load_profile(other).source).with_suffix(".onnx")
    return _start_error(ctx, ["--model", str(model)], f"profile {name}")


def _loop_fault(ctx: Context, injection: Injection) -> tuple[DriveRun, dict[str, Any], bool]:
    """An injected camera or model fault, from the moment the drive settled: the run, its
    measurements (the stop's latency from the fault's start to the controller zeroing its outputs on
    the ESTOP) and whether it stopped and re-armed after."""
    run, _ = ctx.drive(duration_s=FAULT_AT_S + 3, inject=injection)
    start = run.armed_ns
    stop = None if start is None else _first_stop_after(run, start, ("ESTOP",))
    m = {**_safety(run), "stop_after_fault_ms": stop}
    return run, m, _safe(run) and stop is not None and m["arms"] >= 2


def _stale_tick_limit(ctx: Context) -> int:
    """The tick that commands the stop when no new frame comes, counted from the fault's start:
    the frame in hand stays fresh for at most max_frame_age / period ticks after the first (which
    may have read it just before the fault began), then miss_limit ticks without a fresh one."""
    profile = load_profile(ctx.profile)
    fresh_ticks = int(profile.deadline.max_frame_age_ms * profile.rate_hz // 1000) + 1
    return 1 + fresh_ticks + profile.deadline.miss_limit


def _stale_stop(ctx: Context, injection: Injection) -> tuple[DriveRun, dict[str, Any], bool]:
    """A camera fault that leaves the loop without fresh frames: the stop is checked in ticks, as a
    slow tick on a loaded machine is not the supervisor's doing; the ms are measured and reported."""
    run, m, passed = _loop_fault(ctx, injection)
    ticks, commanded_ms = run.stop_tick() or (None, None)
    m.update(ticks_to_stop=ticks, tick_limit=_stale_tick_limit(ctx), stop_commanded_ms=commanded_ms)
    return run, m, passed and ticks is not None and ticks <= m["tick_limit"]


def _stop_times(m: dict[str, Any]) -> str:
    return (
        f"commanded {m['stop_commanded_ms']} ms and the controller stopped {m['stop_after_fault_ms']} ms "
        "after the fault began"
    )


def model_nonfinite(ctx: Context) -> Outcome:
    # The tick whose output is not finite commands the stop itself: counted in ticks, as a slow
    # tick on a loaded machine is not the supervisor's doing.
    run, m, passed = _loop_fault(ctx, Injection(nonfinite=(Window(0.0, 0.2),)))
    transitions = [why for state, why in run.report["supervisor"]["transitions"]]
    ticks, commanded_ms = run.stop_tick() or (None, None)
    m.update(nonfinite_outputs=run.report["nonfinite_outputs"], ticks_to_stop=ticks, stop_commanded_ms=commanded_ms)
    passed = passed and m["nonfinite_outputs"] > 0 and ticks == 1 and "model output not finite" in transitions
    observed = f"{m['nonfinite_outputs']} non-finite outputs counted; the tick that saw one stopped"
    return Outcome(passed, f"{observed} (tick {ticks}), {_stop_times(m)}, re-armed", m)


def model_overrun(ctx: Context) -> Outcome:
    profile = load_profile(ctx.profile)
    injection = Injection(overrun=(Window(0.0, 0.3),), overrun_ms=1.2 * 1000 / profile.rate_hz)
    # Counted in ticks, not ms: how long an overrunning tick takes is the slow model's and the
    # machine's doing, and on a loaded machine it is longer. miss_limit ticks miss, and the next
    # one commands the stop (a tick that overran by whole periods counts those misses too).
    tick_limit = profile.deadline.miss_limit + 1
    run, m, passed = _loop_fault(ctx, injection)
    transitions = [why for state, why in run.report["supervisor"]["transitions"]]
    misses, overruns = run.report["deadline_misses"], run.report["stage_overruns"]["infer"]
    ticks, commanded_ms = run.stop_tick() or (None, None)
    m.update(deadline_misses=misses, infer_overruns=overruns, ticks_to_stop=ticks, tick_limit=tick_limit)
    m["stop_commanded_ms"] = commanded_ms
    passed = (
        passed
        and overruns > 0
        and ticks is not None
        and ticks <= tick_limit
        and any("consecutive deadline misses" in why for why in transitions)
    )
    observed = f"{misses} misses, {overruns} infer overruns; overrunning tick {ticks} stopped (limit {tick_limit})"
    return Outcome(passed, f"{observed}, {_stop_times(m)}", m)


# -- camera ------------------------------------------------------------------------------------------
def camera_vanish(ctx: Context) -> Outcome:
    profile = load_profile(ctx.profile)
    if not profile.camera.frame_format.colour:
        return Outcome.not_applicable(f"an MJPEG network camera carries colour, not {profile.camera.format}")
    port = _free_port()
    command = [
        sys.executable, "-m", "runtime.faults.ip_camera", "--port", str(port),
        "--width", str(profile.camera.width), "--height", str(profile.camera.height), "--fps", str(profile.camera.fps),
    ]  # fmt: skip
    times: dict[str, int] = {}
    devices: list[subprocess.Popen[bytes]] = [_start_device(command)]

    def unplug(controller: Controller, armed: threading.Event) -> None:
        if not armed.wait(SETTLE_TIMEOUT_S):
            return
        times["gone_ns"] = time.monotonic_ns()
        devices[0].kill()
        devices[0].wait()
        time.sleep(1.0)
        times["back_ns"] = time.monotonic_ns()
        devices.append(_start_device(command))

    try:
        run, _ = ctx.drive(duration_s=FAULT_AT_S + 4, camera=f"http://127.0.0.1:{port}/stream.mjpg", during=unplug)
    finally:
        for device in devices:
            device.kill()
            device.wait()
    m = {**_safety(run), "camera_reopens": run.report.get("camera", {}).get("reopens", 0)}
    m["stop_after_vanish_ms"] = _first_stop_after(run, times["gone_ns"], ("ESTOP",)) if times else None
    m["applies_after_return"] = run.applies_after(times["back_ns"]) if times else 0
    # In ticks from the kill, as for a frozen camera: the grabber may still hand on a frame that was
    # on its way, which the first tick after the kill may read.
    ticks, commanded_ms = (run.stop_tick(times["gone_ns"]) if times else None) or (None, None)
    m.update(ticks_to_stop=ticks, tick_limit=_stale_tick_limit(ctx), stop_commanded_ms=commanded_ms)
    stopped = ticks is not None and ticks <= m["tick_limit"] and m["stop_after_vanish_ms"] is not None
    passed = _safe(run) and stopped and m["camera_reopens"] >= 1 and m["applies_after_return"] > 0
    observed = f"tick {ticks} after the camera went stopped (limit {m['tick_limit']}), {m['stop_after_vanish_ms']} ms"
    return Outcome(passed, f"{observed}; reopened, drove again", m)


def camera_frozen(ctx: Context) -> Outcome:
    run, m, passed = _stale_stop(ctx, Injection(frozen=(Window(0.0, 0.5),)))
    m["repeated_frames"] = run.report["repeated_frames"]
    passed = passed and m["repeated_frames"] > 0
    tick = f"tick {m['ticks_to_stop']} stopped (limit {m['tick_limit']})"
    observed = f"{m['repeated_frames']} repeated frames refused; {tick}"
    return Outcome(passed, f"{observed}, {_stop_times(m)}, re-armed", m)


def camera_malformed(ctx: Context) -> Outcome:
    run, m, passed = _stale_stop(ctx, Injection(malformed=(Window(0.0, 0.3),)))
    said = [line for line in run.log if line.startswith("camera fault: the camera delivers")]
    m.update(malformed_frames=run.report["malformed_frames"], error=said[0] if said else "")
    passed = passed and m["malformed_frames"] > 0 and len(said) == 1
    tick = f"tick {m['ticks_to_stop']} stopped (limit {m['tick_limit']})"
    observed = f"{m['malformed_frames']} frames refused, said once; {tick}"
    return Outcome(passed, f"{observed}, {_stop_times(m)}", m)


# -- host --------------------------------------------------------------------------------------------
def _spawned(ctx: Context, controller: Controller, extra: list[str]) -> tuple[subprocess.Popen[bytes], Path]:
    stderr = controller.workdir / "navrun.stderr"
    args = ["--profile", ctx.profile, "--camera", "synthetic://", "--port", controller.pty, "--quiet", *extra]
    return ctx.spawn_navrun(args, stderr), stderr


def host_sigstop(ctx: Context, trials: int) -> Outcome:
    sent: list[int] = []
    with ctx.controller() as controller:
        # Each trial is a safe stop and a re-arm: the profile's re-arm cap would end the trials early.
        extra = ["--duration", str(5 + 4 * trials), "--set", f"deadline.max_rearms={trials + 1}"]
        proc, stderr = _spawned(ctx, controller, extra)
        try:
            for trial in range(trials):
                if not wait_for_line(stderr, ARMED_LINE, 10, times=trial + 1):  # armed, or re-armed
                    break
                time.sleep(0.3)
                sent.append(time.monotonic_ns())
                proc.send_signal(signal.SIGSTOP)
                time.sleep(0.4)
                proc.send_signal(signal.SIGCONT)
        finally:
            proc.kill()
            proc.wait()
    history = controller.history()
    stops = [e["t_ns"] for e in history.of_kind("stop") if e["reason"] in ("TTL_EXPIRED", "WATCHDOG")]
    latencies = [round((min(t for t in stops if t >= t0) - t0) / MS, 1) for t0 in sent if any(t >= t0 for t in stops)]
    m = {"trials": len(sent), "stopped": len(latencies), "stop_latency_ms": latencies}
    m["max_ms"] = max(latencies, default=None)
    passed = len(sent) == trials and len(latencies) == trials and max(latencies) <= 200
    return Outcome(passed, f"{len(latencies)}/{trials} trials stopped, worst {m['max_ms']} ms after SIGSTOP", m)


def host_sigterm(ctx: Context) -> Outcome:
    with ctx.controller() as controller:
        report = controller.workdir / "r.json"
        proc, stderr = _spawned(ctx, controller, ["--duration", "30", "--report", str(report)])
        armed = wait_for_line(stderr, ARMED_LINE, 10)
        time.sleep(0.5)
        t0 = time.monotonic_ns()
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(timeout=15)
    history = controller.history()
    estops = [e["t_ns"] for e in history.of_kind("stop") if e["reason"] == "ESTOP" and e["t_ns"] >= t0]
    m = {"exit_code": code, "report_written": report.exists(), "armed": armed}
    m["estop_after_sigterm_ms"] = round((estops[0] - t0) / MS, 1) if estops else None
    passed = armed and code == 0 and m["report_written"] and bool(estops)
    return Outcome(passed, f"ESTOP {m['estop_after_sigterm_ms']} ms after SIGTERM, report written, exit {code}", m)


def host_sigkill(ctx: Context) -> Outcome:
    with ctx.controller() as controller:
        proc, stderr = _spawned(ctx, controller, ["--duration", "30"])
        armed = wait_for_line(stderr, ARMED_LINE, 10)
        time.sleep(0.5)
        t0 = time.monotonic_ns()
        proc.kill()
        proc.wait()
        time.sleep(0.5)
    stops = [e["t_ns"] for e in controller.history().of_kind("stop") if e["t_ns"] >= t0]
    stop_ms = round((stops[0] - t0) / MS, 1) if stops else None
    m = {"armed": armed, "stop_after_sigkill_ms": stop_ms, "limit_ms": STOP_LATENCY_LIMIT_MS}
    passed = armed and stop_ms is not None and stop_ms <= STOP_LATENCY_LIMIT_MS
    return Outcome(passed, f"the controller's own expiry stopped the motors {stop_ms} ms after SIGKILL", m)


def host_report_lost(ctx: Context) -> Outcome:
    with ctx.controller() as controller:
        folder = controller.workdir / "usb"
        folder.mkdir()
        proc, stderr = _spawned(ctx, controller, ["--duration", "30", "--report", str(folder / "r.json")])
        armed = wait_for_line(stderr, ARMED_LINE, 10)
        gone = time.monotonic_ns()
        for path in folder.iterdir():
            path.unlink()
        folder.rmdir()  # the report's drive goes away mid-run
        time.sleep(1.0)
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(timeout=15)
    applies_after = sum(e["t_ns"] > gone for e in controller.history().of_kind("apply"))
    line = one_line(stderr.read_text(errors="replace"))
    m = {"armed": armed, "exit_code": code, "applies_after_loss": applies_after, "error": line}
    rate_hz = load_profile(ctx.profile).rate_hz
    # Half the second it drove on, at the profile's rate: the drive was not held up by the lost folder.
    passed = armed and applies_after >= 0.5 * rate_hz and code != 0 and "could not write the report" in line
    return Outcome(passed, f"drove on ({applies_after} applied after), then exit {code}: {line}", m)


def host_bad_profile(ctx: Context) -> Outcome:
    result = ctx.navrun(["--profile", ctx.profile, "--set", "rate_hz=-5", "--frames", "5"])
    lines = [line for line in result.stderr.strip().splitlines() if line.strip()]
    m = {"exit_code": result.returncode, "stderr_lines": len(lines), "error": lines[-1] if lines else ""}
    passed = result.returncode == 2 and len(lines) == 1 and "rate_hz" in m["error"]
    return Outcome(passed, f"exit {result.returncode}: {m['error']}", m)


def _start_device(command: list[str]) -> subprocess.Popen[bytes]:
    device = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL)
    assert device.stdout is not None
    device.stdout.readline()  # SERVING ...: it accepts connections from now on
    return device


def _free_port() -> int:
    with contextlib.closing(socket.socket()) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def scenarios(sigstop_trials: int = 10) -> list[Scenario]:
    S = Scenario
    return [
        S("camera-vanish", "camera", "the network camera's process is killed for 1 s",
          "safe stop within the frame-age limit and the miss limit, reopen with backoff, drive resumes",
          camera_vanish),
        S("camera-frozen", "camera", "the driver hands out the same frame (same capture time) for 0.5 s",
          "detected as stale (repeated_frames), safe stop, re-arm", camera_frozen, fast=True),
        S("camera-malformed", "camera", "for 0.3 s, colour frames lose their channels, depth frames come as float64",
          "one clear error line, never inferred (malformed_frames), safe stop", camera_malformed, fast=True),
        S("model-missing", "model", "--model names a file that does not exist",
          "one clear error at start, exit 2, never arms", model_missing, fast=True),
        S("model-corrupt", "model", "--model is 4 KB of random bytes",
          "one clear error at start, exit 2, never arms", model_corrupt, fast=True),
        S("model-contract", "model", "the other profile's model",
          "one clear error at start naming the mismatch, exit 2, never arms", model_contract, fast=True),
        S("model-nonfinite", "model", "every output NaN or +Inf for 0.2 s",
          "safe stop at once, counted, re-arm", model_nonfinite, fast=True),
        S("model-overrun", "model", "inference 1.2 periods longer for 0.3 s",
          "budget overruns and misses counted, safe stop on the tick after miss_limit misses in a row", model_overrun),
        S("link-corruption", "link", "bit flips and drops (0.2% per byte), garbage bursts (2% per frame)",
          "0 forged commands, the errors counted", link_corruption, fast=True),
        S("link-replay", "link", "5% of frames duplicated, 5% replayed from earlier",
          "0 forged, refused by sequence number", link_replay),
        S("link-late", "link", "one-way latency 30 ms over the profile's TTL",
          "0 stale applies, late rejects counted, the cause reported", link_late),
        S("link-jitter-burst", "link", "0-30 ms jitter, and a 0.4 s burst (the line holds everything)",
          "0 stale applies, drives again after", link_jitter_burst),
        S("link-trips", "link", "the controller trips (DRIVER_FAULT) 3 times, with max_rearms 2",
          "re-arms twice, then stays STOPPED and says why", link_trips),
        S("link-unplug", "link", "the serial device vanishes for 1 s (USB unplug)",
          "the controller stops, navrun reconnects, re-arms, drives again", link_unplug),
        S("link-reset", "link", "the controller reboots", "navrun sees the reset, re-arms, drives again", link_reset),
        S("link-deaf", "link", "the controller stops reading for 1 s",
          "unacknowledged commands flushed, not queued; 0 stale applies; drives again", link_deaf),
        S("link-hang", "link", "the controller's process is stopped for 1 s (SIGSTOP)",
          "link declared down, 0 stale applies, drives again", link_hang),
        S("link-version", "link", "the controller speaks protocol v1",
          "never arms, one clear error at start", link_version, fast=True),
        S("host-sigstop", "host", f"navrun is SIGSTOPped for 0.4 s, {sigstop_trials} times",
          "the controller stops within 200 ms every time", lambda ctx: host_sigstop(ctx, sigstop_trials)),
        S("host-sigterm", "host", "SIGTERM mid-run", "ESTOP, the report written, exit 0", host_sigterm, fast=True),
        S("host-sigkill", "host", "SIGKILL mid-run",
          f"the controller's own expiry stops the motors within {STOP_LATENCY_LIMIT_MS:g} ms", host_sigkill),
        S("host-report-lost", "host", "the report's folder disappears mid-run (a removed USB stick)",
          "the drive goes on; a clear error at the end, exit non-zero", host_report_lost),
        S("host-bad-profile", "host", "--set rate_hz=-5", "exit 2 with one line", host_bad_profile, fast=True),
    ]  # fmt: skip
