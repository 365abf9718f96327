"""`navrun bench --compare`: configurations side by side, as ratios against the profile's own.

The machine's noise drifts over seconds, so no variant gets a quiet minute the others did not:
every variant runs in short blocks, round-robin in a rotating order, and each variant's blocks are
pooled. In-loop
variants are whole runs of the real loop with one setting changed. Two stage-alone variants time
one stage by itself, in the same rounds: the preprocessing with another resize (a model is never
driven with preprocessing its contract does not name), a bare `InferenceSession.run` loop on the
same model with the profile's thread settings, the floor that the loop's inference stands on,
and, where torch is installed, the same network in PyTorch eager mode.

The bare session runs twice: back to back, and released at the loop's rate by the loop's own
Ratekeeper. A call that follows a sleep runs on cold caches and is slower (docs/latency.md), so
only the paced one measures what the runtime adds; the back-to-back one is the machine's best.
Stage-alone variants run under the profile's realtime settings, as the loop does.
"""

import importlib.util
import json
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from firmware_bridge.ratekeeper import Ratekeeper
from profiles import Profile
from runtime.build import SPIN_NS
from runtime.capture.synthetic import SyntheticCamera
from runtime.drive import DriveOptions, drive
from runtime.infer import ModelRunner
from runtime.loop import SERIES, ControlLoop
from runtime.onnxruntime_log import onnxruntime
from runtime.pipeline import load_pipeline
from runtime.preprocess import preprocessor_for
from runtime.processes import TORCH_BASELINE
from runtime.realtime import apply_realtime
from runtime.timing import LatencyRecord

ROUNDS = 3
# ONNX Runtime's AzureExecutionProvider sends inference to a remote endpoint: not a device here.
NOT_LOCAL = {"AzureExecutionProvider"}
BARE = "bare InferenceSession.run, back to back (infer)"
BARE_PACED = "bare InferenceSession.run, at the loop's rate (infer)"


@dataclass
class Variant:
    name: str
    sets: list[str] = field(default_factory=list)  # profile overrides for an in-loop variant
    model: str | None = None
    stage_alone: Callable[[int], list[int]] | None = None  # times one stage n times, in ns
    stage: str = ""  # the series a stage-alone variant's samples belong to
    record: LatencyRecord = field(default_factory=lambda: LatencyRecord(SERIES))


class Pool:
    """The observer of one block: adds the block's latencies to its variant's record."""

    def __init__(self, record: LatencyRecord) -> None:
        self.record = record

    def after_tick(self, loop: ControlLoop) -> None:
        pass

    def report(self, loop: ControlLoop) -> dict[str, Any]:
        self.record.merge(loop.latency)
        return {}


def variants(profile: Profile, int8_model: Path | None, period_ns: int) -> list[Variant]:
    found = [Variant("default (the profile's)")]
    for threads, spinning in ((2, False), (1, True), (2, True)):
        sets = [f"model.intra_op_threads={threads}", f"model.intra_op_spinning={str(spinning).lower()}"]
        name = f"{threads} thread{'s' if threads > 1 else ''}, spinning {'on' if spinning else 'off'}"
        found.append(Variant(name, sets))
    available = onnxruntime().get_available_providers()
    wanted = [p for p in profile.model.providers if p in available]
    for provider in available:
        if wanted and provider != wanted[0] and provider not in NOT_LOCAL:
            found.append(Variant(f"provider {provider}", [f'model.providers=["{provider}"]']))
    if int8_model is not None:
        found.append(Variant(f"INT8 model {int8_model.name}", model=str(int8_model)))
    pipeline = load_pipeline(profile)
    runner = pipeline.first
    frame = _frame(profile)
    # A bare session is fed the frame alone: a pipeline, recurrent state or extra inputs need the runtime.
    if len(pipeline.models) == 1 and not runner.contract.state and not runner.contract.extra_inputs:
        found.append(Variant(BARE, stage_alone=_bare_session(runner, frame, profile, None), stage="infer"))
        paced = _bare_session(runner, frame, profile, period_ns)
        found.append(Variant(BARE_PACED, stage_alone=paced, stage="infer"))
        if importlib.util.find_spec("torch") is not None and importlib.util.find_spec("export") is not None:
            torch_eager = _torch_eager(runner, profile)
            found.append(Variant("PyTorch eager, same network (infer)", stage_alone=torch_eager, stage="infer"))
    if profile.preprocess.kind == "image":
        for interpolation in ("area", "linear"):
            timed = _preprocess_alone(profile, runner, frame, interpolation)
            name = f"preprocess alone, {interpolation} (preprocess)"
            found.append(Variant(name, stage_alone=timed, stage="preprocess"))
    return found


def compare(
    profile_ref: str, profile: Profile, rate_hz: float, base_sets: list[str], ticks: int, int8_model: Path | None
) -> dict[str, Any]:
    chosen = variants(profile, int8_model, round(1e9 / rate_hz))
    apply_realtime(profile.realtime)
    block = max(1, ticks // ROUNDS)
    for round_ in range(ROUNDS):
        # A new order each round: no variant always runs first, or right after the same one.
        for variant in chosen[round_:] + chosen[:round_]:
            print(f"bench --compare: round {round_ + 1}/{ROUNDS}: {variant.name}", file=sys.stderr)
            if variant.stage_alone is not None:
                for ns in variant.stage_alone(block):
                    variant.record.add(variant.stage, ns)
                continue
            pool = Pool(variant.record)
            options = DriveOptions(
                profile=profile_ref,
                sets=[*base_sets, *variant.sets],
                camera="synthetic://",
                port="sim://",
                model=variant.model,
                frames=block,
                quiet=True,
                observer=pool,
            )
            drive(options)
    return _table(chosen)


def _table(chosen: list[Variant]) -> dict[str, Any]:
    base = chosen[0].record
    rows = []
    for variant in chosen:
        row: dict[str, Any] = {"variant": variant.name}
        for series in ("end_to_end", "infer", "preprocess"):
            summary = variant.record.summary_ms(series)
            reference = base.summary_ms(series)
            row[series] = summary
            row[f"{series}_p99_ratio"] = (
                None if summary["p99"] is None or not reference["p99"] else round(summary["p99"] / reference["p99"], 3)
            )
        rows.append(row)
    e2e_p99 = base.summary_ms("end_to_end")["p99"]
    return {
        "rounds": ROUNDS,
        "variants": rows,
        "end_to_end_p99_over_bare_session_p99": _over_bare(e2e_p99, chosen, BARE),
        "end_to_end_p99_over_paced_bare_session_p99": _over_bare(e2e_p99, chosen, BARE_PACED),
    }


def _over_bare(e2e_p99: float | None, chosen: list[Variant], bare_name: str) -> float | None:
    bare = next(v.record for v in chosen if v.name == bare_name).summary_ms("infer")["p99"]
    return None if e2e_p99 is None or not bare else round(e2e_p99 / bare, 3)


def format_table(result: dict[str, Any]) -> str:
    def cell(summary: dict[str, Any], ratio: float | None) -> str:
        if summary["p50"] is None:
            return "-"
        against = "-" if ratio is None else f"{ratio:.2f}x"  # the default may have no sample here
        return f"{summary['p50']:.3f} / {summary['p99']:.3f} ({against})"

    lines = [
        "| variant | end to end p50 / p99 ms (p99 ratio) | infer | preprocess |",
        "|---|---|---|---|",
    ]
    for row in result["variants"]:
        cells = [cell(row[s], row[f"{s}_p99_ratio"]) for s in ("end_to_end", "infer", "preprocess")]
        lines.append(f"| {row['variant']} | " + " | ".join(cells) + " |")
    lines.append("")
    for key, bare in (("paced_bare", "paced at the loop's rate"), ("bare", "back to back")):
        ratio = result[f"end_to_end_p99_over_{key}_session_p99"]
        if ratio is not None:
            lines.append(f"the loop's end-to-end p99 is {ratio:.2f}x the p99 of the bare session {bare}")
    return "\n".join(lines)


def _frame(profile: Profile) -> np.ndarray:
    config = profile.camera
    camera = SyntheticCamera(
        config.frame_format,
        config.width,
        config.height,
        config.fps,
        event_bins=config.event_bins,
        event_window_ms=config.event_window_ms,
    )
    camera.open()
    frame = camera.read_latest()
    assert frame is not None  # a synthetic camera has frame 0 as soon as it opens
    return frame.pixels


def _bare_session(
    runner: ModelRunner, frame: np.ndarray, profile: Profile, period_ns: int | None
) -> Callable[[int], list[int]]:
    """session.run on a preprocessed frame, and nothing else: the session navrun itself made."""
    preprocess = preprocessor_for(runner.contract.preprocess, profile.camera.frame_format)
    feed = {runner.contract.input.name: preprocess(frame).copy()}
    return _timed(lambda: runner.session.run(None, feed), period_ns)


def _timed(call: Callable[[], object], period_ns: int | None = None) -> Callable[[int], list[int]]:
    """n calls, each timed alone, in ns: back to back, or one per period_ns, woken as the loop is."""

    def timed(n: int) -> list[int]:
        keeper = None if period_ns is None else Ratekeeper(period_ns, spin_ns=SPIN_NS)
        samples = []
        for _ in range(n):
            if keeper is not None:
                keeper.wait()
            start = time.perf_counter_ns()
            call()
            samples.append(time.perf_counter_ns() - start)
        return samples

    return timed


def _torch_eager(runner: ModelRunner, profile: Profile) -> Callable[[int], list[int]]:
    """In a child process (export.torch_baseline): the runtime itself never loads torch."""
    command = [sys.executable, "-m", TORCH_BASELINE, "--arch", runner.contract.arch]
    command += ["--classes", str(len(profile.steering.classes_deg)), "--threads", str(profile.model.intra_op_threads)]

    def timed(n: int) -> list[int]:
        result = subprocess.run([*command, "--iterations", str(n)], capture_output=True, text=True, check=True)
        return json.loads(result.stdout)["samples_ns"]

    return timed


def _preprocess_alone(
    profile: Profile, runner: ModelRunner, frame: np.ndarray, interpolation: str
) -> Callable[[int], list[int]]:
    spec = replace(runner.contract.preprocess, interpolation=interpolation)
    preprocess = preprocessor_for(spec, profile.camera.frame_format)
    return _timed(lambda: preprocess(frame))
