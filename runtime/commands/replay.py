"""`navrun replay FILE.mcap [--model M.onnx] [--report R.json]`: rerun a recorded drive's frames
through the preprocessing, model and filter, as fast as they go, and compare the commands.

Every tick is decided by the loop's own Decider, with the supervisor's recorded action applied
after it, so the filter, the fed-back previous command and the recurrent state are reset where
the drive reset them. With the model that drove, on lossless frames, every command comes out
bit-identical; with another model, the ticks whose command changed and the confusion between
the recorded class and the new one say what the new model would have done on that drive.
"""

import argparse
import logging
import sys
import tempfile
from dataclasses import asdict
from pathlib import Path
from typing import Any

from runtime.build import Models, aim, decider_for
from runtime.decider import Inference
from runtime.drive import check_writable_folder
from runtime.errors import ModelError
from runtime.pipeline import Pipeline, existing_model, pipeline_of, with_stage_replaced
from runtime.recording.reader import Recording
from runtime.recording.schema import GOAL_ATTACHMENT
from runtime.report import sha256_of, write_report
from runtime.supervisor import Action

HELP = "rerun a recording's frames through a model and filter; count the commands that change"
log = logging.getLogger("navrun")
PROGRESS_EVERY = 1000  # ticks


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("recording", type=Path, help="a navrun --record FILE.mcap")
    parser.add_argument(
        "--model",
        help="ONNX model to replay with (default: the one that drove); of a pipeline, NAME=FILE replaces one",
    )
    parser.add_argument("--report", type=Path, help="write the comparison as JSON here")


def run(args: argparse.Namespace) -> int:
    check_writable_folder("--report", args.report)
    recording = Recording(args.recording)
    if recording.cut is not None:  # a kill or a power cut ended the drive: replay what was written
        log.warning("%s", recording.cut.line(recording.path))
    pipeline = _pipeline(recording, args.model)
    result = replay(recording, pipeline)
    print(_summary(result))
    if args.report is not None:
        write_report(result, args.report)
    return 0


def replay(recording: Recording, pipeline: Pipeline) -> dict[str, Any]:
    profile = recording.profile
    models = Models.of(pipeline, profile)
    with tempfile.TemporaryDirectory() as folder:
        goal = None
        if recording.goal_png is not None:  # the view the drive steered towards: the world's, say
            goal = Path(folder) / GOAL_ATTACHMENT
            goal.write_bytes(recording.goal_png)
        aim(models, profile, goal)
    decider = decider_for(profile, pipeline, models.preprocess)
    classes = len(profile.steering.classes_deg)
    confusion = [[0] * (classes + 1) for _ in range(classes + 1)]  # the last row and column: no class
    compared = {"ticks": 0, "inferred": 0, "changed_commands": 0, "changed_classes": 0, "identical_logits": 0}
    missing_ticks, expected_tick = 0, None
    for tick in recording.ticks():
        fields = tick.fields
        if expected_tick is not None and fields["tick"] != expected_tick:
            missing_ticks += fields["tick"] - expected_tick  # dropped by the recorder: the state drifts from here
        expected_tick = fields["tick"] + 1
        inference: Inference | None = None
        if tick.pixels is not None:
            inference = decider.infer(tick.pixels, _no_clock)
            compared["inferred"] += 1
            if fields["logits"] == inference.logits[0].tolist():
                compared["identical_logits"] += 1
        command = decider.command_for(Action(fields["action"]))
        compared["ticks"] += 1
        asked = None if command is None else asdict(command)
        compared["changed_commands"] += asked != fields["command"]
        if inference is not None:
            old, new = fields["filtered"], decider.filtered
            compared["changed_classes"] += old != new
            row = classes if old is None or old < 0 else old  # none: not finite, or driven by hand with no model
            confusion[row][classes if new is None else new] += 1
        if compared["ticks"] % PROGRESS_EVERY == 0:
            print(f"replay: {compared['ticks']} of {recording.tick_count} ticks", file=sys.stderr)
    return {
        "recording": str(recording.path),
        "profile": profile.name,
        "frame_codec": recording.frame_codec,
        "models": [{"name": name, "path": str(r.path), "sha256": sha256_of(r.path)} for name, r in pipeline.models],
        **compared,
        "missing_ticks": missing_ticks,
        "confusion": {"classes_deg": list(profile.steering.classes_deg), "rows_recorded_columns_replayed": confusion},
    }


def _no_clock() -> int:
    """Replay times nothing: the stages' timings are the recording's."""
    return 0


def _pipeline(recording: Recording, override: str | None) -> Pipeline:
    """The models that drove, unchanged since (by sha256), or the one given instead (of a
    pipeline, NAME=FILE: that stage's instead, the others as they drove)."""
    profile = recording.profile
    if override is not None and len(recording.models) <= 1:
        # A drive by hand before the profile had a model recorded none: the new one takes its place.
        name = recording.models[0].name if recording.models else "model"
        return pipeline_of([(name, existing_model(override))], profile)
    if not recording.models:
        raise ModelError(f"{recording.path} was driven by hand with no model; pass --model to see what one would do")
    files = with_stage_replaced([(m.name, m.path) for m in recording.models], override)
    for model, (_, path) in zip(recording.models, files, strict=True):
        if path != model.path:
            continue
        if not model.path.is_file():
            raise ModelError(f"{recording.path} was driven by {model.path}, which is not here; pass --model")
        if sha256_of(model.path) != model.sha256:
            raise ModelError(f"{model.path} has changed since {recording.path} was recorded; pass --model to use it")
    return pipeline_of(files, profile)


def _summary(result: dict[str, Any]) -> str:
    lines = [
        f"replayed {result['ticks']} ticks ({result['inferred']} frames) of {result['recording']}: "
        f"{result['changed_commands']} commands changed, {result['changed_classes']} classes changed, "
        f"{result['identical_logits']} of {result['inferred']} logits bit-identical"
    ]
    if result["missing_ticks"]:
        lines.append(
            f"the recording dropped {result['missing_ticks']} ticks: the replay's filter and state drift there"
        )
    if result["changed_classes"]:
        labels = [f"{deg:+g}" for deg in result["confusion"]["classes_deg"]] + ["none"]
        lines.append("recorded class (rows) against replayed (columns):")
        lines.append("        " + " ".join(f"{label:>6}" for label in labels))
        for label, row in zip(labels, result["confusion"]["rows_recorded_columns_replayed"], strict=True):
            lines.append(f"  {label:>6}" + " ".join(f"{n:6d}" for n in row))
    return "\n".join(lines)
