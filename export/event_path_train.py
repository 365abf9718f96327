"""`navrun train --arch event-path`: the event pipeline's path stage, taught by driving the route.

Teach and repeat ("Depth Estimation in Sparse Path Networks") means a route is taught by driving it.
A taught drive is recorded (`navrun teleop --record`, or a network's own drive), and `navrun dataset
from-recording` keeps each driven tick's voxel grid as capture binned it, labelled with the class
nearest the command sent. Stage 2, the CNN-LSTM, learns left / forward / right from the depth that
stage 1 gives for those grids, through the runtime's own preprocessing and model runner: the input
it will get when it drives. Stage 1 is not retrained here: a real event camera has no depth beside
it to learn from.

A left-out frame (a hold, a stop, a standstill) breaks a drive: the runtime zeroes the LSTM's state
at every arm and safe stop, so each stretch of driving between them (the dataset's parts) trains
from a zero state. A tick without a new frame does not: the network did not run on it either.
Whole recordings go to one side of the train / held-out split.
"""

import sys
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from export.contracts import path_contract, provenance
from export.data import DatasetError, Sample, dataset_sha256, split_by_sequence
from export.event_models import PathConfig
from export.event_train import Drives, EventTrainOptions, train_path
from export.onnx_export import ParityResult, export_checked
from export.recording_dataset import read_voxel_grid
from export.sim_recording import tick_of
from profiles import Profile
from profiles.schema import VoxelPreprocess
from runtime.infer import ModelRunner
from runtime.pipeline import stage_files
from runtime.preprocess import VoxelPreprocessor

DEPTH_STAGE = "depth"


def depth_stage_model(profile: Profile) -> Path:
    """The profile's own stage 1, which the path stage is taught to follow."""
    for name, path in stage_files(profile):
        if name == DEPTH_STAGE:
            return path
    raise DatasetError(f"profile {profile.name} has no model stage named {DEPTH_STAGE!r} to give the path stage depth")


def stretches(samples: Sequence[Sample]) -> list[list[Sample]]:
    """The samples of each stretch of driving (a frame's name less its tick: from-recording's
    <recording>_<part>, a simulated drive's <course>), each in tick order."""
    runs: dict[str, list[Sample]] = defaultdict(list)
    for sample in samples:
        runs[sample.frame.stem.rsplit("_", 1)[0]].append(sample)
    return [sorted(runs[name], key=lambda s: tick_of(s.frame)) for name in sorted(runs)]


def drives_from_samples(samples: Sequence[Sample], profile: Profile, depth: ModelRunner) -> Drives:
    """The voxel grids of the samples through the runtime's preprocessing, and stage 1's depth of each."""
    preprocess = profile.preprocess
    if not isinstance(preprocess, VoxelPreprocess):
        raise DatasetError(f"profile {profile.name} does not bin events (preprocess.kind {preprocess.kind!r})")
    resize = VoxelPreprocessor(preprocess)
    voxels, depths, labels, bounds, ordered = [], [], [], [], []
    runs = stretches(samples)
    bar = tqdm(total=len(samples), desc="stage 1 depth", unit="tick", file=sys.stderr, disable=None)
    for run in runs:
        bounds.append((len(labels), len(labels) + len(run)))
        for sample in run:
            grid = read_voxel_grid(sample.frame)
            if grid.dtype != np.float32 or grid.ndim != 3 or grid.shape[0] != preprocess.bins:
                raise DatasetError(
                    f"{sample.frame}: a {grid.dtype} array of {grid.shape}, not a voxel grid of {preprocess.bins} "
                    "bins (was it written by `navrun dataset from-recording`?)"
                )
            tensor = resize(grid).copy()
            voxels.append(tensor)
            depths.append(depth.run(tensor).copy())
            labels.append(sample.label)
            ordered.append(sample)
            bar.update()
    bar.close()
    return Drives(np.concatenate(voxels), np.concatenate(depths), np.array(labels, np.int64), bounds, ordered)


def train_path_stage(
    samples: Sequence[Sample],
    profile: Profile,
    depth_model: Path,
    options: EventTrainOptions,
    val_fraction: float,
    out: Path,
    data: dict[str, Any],
) -> tuple[Path, dict[str, Any], ParityResult]:
    """out/path.onnx, trained on the recordings' drives from depth_model's depth, with its contract."""
    classes = len(profile.steering.classes_deg)
    wrong = sorted({s.label for s in samples if not 0 <= s.label < classes})
    if wrong:
        raise DatasetError(f"labels {wrong} are not classes of profile {profile.name} ({classes} classes)")
    train_part, held_out_part = split_by_sequence(samples, val_fraction, options.seed)
    depth = ModelRunner(depth_model, profile, takes_frames=True, gives_logits=False)
    train = drives_from_samples(train_part, profile, depth)
    held_out = drives_from_samples(held_out_part, profile, depth)
    longest = max(end - start for start, end in train.bounds)
    if longest < options.window:
        raise DatasetError(
            f"the longest driven stretch is {longest} ticks, shorter than one training window of {options.window}: "
            "drive the route longer without stopping"
        )
    config = PathConfig(classes=classes)
    net, metrics = train_path(train, train.depth, held_out, held_out.depth, options, config)
    metrics = {**metrics, "drives": len(train.bounds), "held_out_drives": len(held_out.bounds)}
    made = provenance(True, options.seed, options.path_epochs, dataset_sha256(train.samples), metrics,
                      {**data, "depth_model": str(depth_model), "options": asdict(options)})  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    path = out / "path.onnx"
    _, parity = export_checked(net, (1, config.input_height, config.input_width), path_contract(config, made), path)
    return path, metrics, parity
