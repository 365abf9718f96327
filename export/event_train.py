"""Training the event pipeline of "Depth Estimation in Sparse Path Networks" from recorded drives of a taught route.

A recorded tick is an event file (the events of the 50 ms before it) with the depth the camera saw
beside it (export/sim_recording.py). Both stages see their input as driving will give it:
- stage 1, EventDepthNet, learns depth from the voxel grid capture bins those events into, through
  the runtime's own preprocessing. The loss is the mean absolute error of depth over
  `max_depth_m`; the measure is the RMSE in metres on drives held out;
- stage 2, PathNet, learns left / forward / right from stage 1's own depth, drive by drive in
  order, by truncated backpropagation through time: each drive is cut into windows of `window`
  ticks, its LSTM state carried from one window to the next and zero at the drive's start, as the
  runtime starts it at every arm. A share of the windows (`reset_share`) starts from a zero state
  too, as the runtime's state is after a safe stop mid-route, so the network learns to find its
  place on the route again from what it sees.
"""

import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch import nn
from tqdm import tqdm

from export.contracts import depth_contract, path_contract, provenance
from export.data import Sample, by_sequence, dataset_sha256, load_depth, read_dataset
from export.event_models import EventDepthConfig, EventDepthNet, PathConfig, PathNet
from export.onnx_export import ParityResult, export_checked
from export.sim_dataset import read_provenance
from export.sim_recording import depth_path, tick_of, tick_time_ns
from profiles import Profile
from profiles.schema import VoxelPreprocess
from runtime.capture.event_format import read_event_file
from runtime.capture.voxel import grid_before
from runtime.preprocess import VoxelPreprocessor


@dataclass(frozen=True)
class EventTrainOptions:
    depth_epochs: int = 6
    path_epochs: int = 10
    depth_every: int = 3  # stage 1 trains on every Nth tick: neighbours 50 ms apart are near copies
    batch_size: int = 32  # stage 1's frames a step
    lr: float = 1e-3  # Adam, both stages
    window: int = 32  # ticks of truncated backpropagation through time (1.6 s at 20 Hz)
    reset_share: float = 0.1  # windows started from a zero state mid-drive, as after a safe stop
    seed: int = 0


@dataclass
class Drives:
    """Every recorded tick of some drives, drive after drive, each in tick order."""

    voxels: np.ndarray  # (N, bins, H, W) float32, the runtime's preprocessed voxel grids
    depth: np.ndarray  # (N, 1, H, W) float32, depth over max_depth_m, clipped to 1
    labels: np.ndarray  # (N,) int64, the expert's class
    bounds: list[tuple[int, int]]  # each drive's [start, end) in the arrays
    samples: list[Sample]

    def __len__(self) -> int:
        return len(self.labels)


def load_drives(folders: list[Path], profile: Profile, config: EventDepthConfig) -> Drives:
    """The recorded drives of `folders` (sim datasets of an event profile), through the runtime's
    capture binning and preprocessing."""
    preprocess = profile.preprocess
    if not isinstance(preprocess, VoxelPreprocess):
        raise ValueError(f"profile {profile.name} does not bin events (preprocess.kind {preprocess.kind!r})")
    camera = profile.camera
    resize = VoxelPreprocessor(preprocess)
    size = (preprocess.width, preprocess.height)
    voxels, depth, labels, bounds, ordered = [], [], [], [], []
    groups = by_sequence(sample for folder in folders for sample in read_dataset(folder))
    bar = tqdm(total=sum(map(len, groups.values())), desc="frames", unit="frame", file=sys.stderr, disable=None)
    for name in sorted(groups):
        drive = sorted(groups[name], key=lambda s: tick_of(s.frame))
        bounds.append((len(labels), len(labels) + len(drive)))
        for sample in drive:
            events = read_event_file(sample.frame, camera.width, camera.height)
            grid = grid_before(events, camera, tick_time_ns(tick_of(sample.frame), profile.rate_hz))
            voxels.append(resize(grid).copy())
            metres = load_depth(depth_path(sample.frame)).astype(np.float32) / 1000.0
            small = cv2.resize(metres, size, interpolation=cv2.INTER_AREA)
            depth.append(np.minimum(small / config.max_depth_m, 1.0)[None, None])
            labels.append(sample.label)
            ordered.append(sample)
            bar.update()
    bar.close()
    return Drives(np.concatenate(voxels), np.concatenate(depth), np.array(labels, np.int64), bounds, ordered)


def depth_rmse_m(net: EventDepthNet, drives: Drives) -> float:
    """RMSE of the depth in metres over every tick of the drives, with depth clipped as trained."""
    error = predict_depth(net, drives.voxels) - drives.depth
    return float(np.sqrt(np.mean(error**2))) * net.config.max_depth_m


def predict_depth(net: EventDepthNet, voxels: np.ndarray) -> np.ndarray:
    net.eval()
    with torch.no_grad():
        return torch.cat([net(torch.from_numpy(voxels[i : i + 256])) for i in range(0, len(voxels), 256)]).numpy()


def train_depth(
    train: Drives, held_out: Drives, options: EventTrainOptions, config: EventDepthConfig
) -> tuple[EventDepthNet, dict[str, Any]]:
    """The weights of the epoch with the lowest held-out RMSE."""
    net = EventDepthNet(config)
    optimizer = torch.optim.Adam(net.parameters(), lr=options.lr)
    generator = torch.Generator().manual_seed(options.seed)
    frames = torch.arange(0, len(train), options.depth_every)
    voxels, depth = torch.from_numpy(train.voxels), torch.from_numpy(train.depth)
    history, best = [], (float("inf"), 0, net.state_dict())
    for epoch in range(1, options.depth_epochs + 1):
        net.train()
        order = frames[torch.randperm(len(frames), generator=generator)]
        total = 0.0
        bar = tqdm(range(0, len(order), options.batch_size), desc=f"depth epoch {epoch}/{options.depth_epochs}",
                   unit="batch", leave=False, file=sys.stderr, disable=None)  # fmt: skip
        for start in bar:
            index = order[start : start + options.batch_size]
            loss = nn.functional.l1_loss(net(voxels[index]), depth[index])
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            total += loss.item() * len(index)
        rmse = depth_rmse_m(net, held_out)
        history.append({"epoch": epoch, "train_l1": round(total / len(order), 5), "held_out_rmse_m": round(rmse, 4)})
        print(f"depth epoch {epoch:2d}  train L1 {total / len(order):.4f}  held-out RMSE {rmse:.3f} m", file=sys.stderr)
        if rmse < best[0]:
            best = (rmse, epoch, {k: v.clone() for k, v in net.state_dict().items()})
    net.load_state_dict(best[2])
    metrics = {"held_out_rmse_m": round(best[0], 4), "best_epoch": best[1], "history": history,
               "train_frames": len(frames), "held_out_frames": len(held_out)}  # fmt: skip
    return net, metrics


def path_accuracy(net: PathNet, depth: np.ndarray, drives: Drives) -> tuple[float, list[list[int]]]:
    """Per-tick accuracy over whole drives, each from a zero state as a repeat starts, and the confusion."""
    net.eval()
    classes = net.config.classes
    confusion = np.zeros((classes, classes), np.int64)
    with torch.no_grad():
        for start, end in drives.bounds:
            logits = net.sequence(torch.from_numpy(depth[start:end])[None])[0]
            np.add.at(confusion, (drives.labels[start:end], logits.argmax(1).numpy()), 1)
    return float(np.trace(confusion) / confusion.sum()), confusion.tolist()


def train_path(
    train: Drives,
    train_depth: np.ndarray,
    held_out: Drives,
    held_out_depth: np.ndarray,
    options: EventTrainOptions,
    config: PathConfig,
) -> tuple[PathNet, dict[str, Any]]:
    """Every training drive runs side by side as one lane of the batch; a window step takes the
    next `window` ticks of each lane that has them. The weights of the epoch with the best
    held-out accuracy are kept."""
    net = PathNet(config)
    optimizer = torch.optim.Adam(net.parameters(), lr=options.lr)
    generator = torch.Generator().manual_seed(options.seed)
    depth, labels = torch.from_numpy(train_depth), torch.from_numpy(train.labels)
    steps = max(end - start for start, end in train.bounds) // options.window
    history, best = [], (-1.0, 0, net.state_dict(), [])
    for epoch in range(1, options.path_epochs + 1):
        net.train()
        hidden = torch.zeros(len(train.bounds), config.hidden)
        cell = torch.zeros(len(train.bounds), config.hidden)
        total, count = 0.0, 0
        for step in tqdm(range(steps), desc=f"path epoch {epoch}/{options.path_epochs}", unit="window",
                         leave=False, file=sys.stderr, disable=None):  # fmt: skip
            # The longest drive has every step's window, so no step is without a lane.
            lanes = [i for i, (s, e) in enumerate(train.bounds) if s + (step + 1) * options.window <= e]
            keep = (torch.rand(len(lanes), 1, generator=generator) >= options.reset_share).float()
            h, c = hidden[lanes] * keep, cell[lanes] * keep
            first = torch.tensor([train.bounds[i][0] + step * options.window for i in lanes])
            index = first[:, None] + torch.arange(options.window)  # (lanes, window) ticks
            features = net.cnn(depth[index.flatten()]).unflatten(0, index.shape)
            loss = torch.zeros(())
            for t in range(options.window):
                h, c = net.lstm(features[:, t], (h, c))
                loss = loss + nn.functional.cross_entropy(net.head(h), labels[index[:, t]])
            loss = loss / options.window
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            hidden[lanes], cell[lanes] = h.detach(), c.detach()
            total += loss.item() * len(lanes)
            count += len(lanes)
        accuracy, confusion = path_accuracy(net, held_out_depth, held_out)
        history.append({"epoch": epoch, "train_loss": round(total / max(1, count), 5), "held_out_accuracy": accuracy})
        print(f"path epoch {epoch:2d}  train loss {total / max(1, count):.4f}  held-out accuracy {accuracy:.3f}",
              file=sys.stderr)  # fmt: skip
        if accuracy > best[0]:
            best = (accuracy, epoch, {k: v.clone() for k, v in net.state_dict().items()}, confusion)
    net.load_state_dict(best[2])
    metrics = {"held_out_accuracy": round(best[0], 4), "best_epoch": best[1], "confusion": best[3],
               "history": history, "train_ticks": len(train), "held_out_ticks": len(held_out)}  # fmt: skip
    return net, metrics


@dataclass(frozen=True)
class EventModels:
    depth: Path
    path: Path
    depth_metrics: dict[str, Any]
    path_metrics: dict[str, Any]
    parity: tuple[ParityResult, ParityResult]


def train_event_pipeline(
    train_folders: list[Path],
    held_out_folders: list[Path],
    profile: Profile,
    options: EventTrainOptions,
    out: Path,
) -> EventModels:
    """Both stages, exported as out/depth.onnx and out/path.onnx with trained contracts."""
    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(options.seed)
    depth_config, path_config = EventDepthConfig(), PathConfig(classes=len(profile.steering.classes_deg))
    train = load_drives(train_folders, profile, depth_config)
    held_out = load_drives(held_out_folders, profile, depth_config)
    data = {"train": [read_provenance(f) for f in train_folders],
            "held_out": [read_provenance(f) for f in held_out_folders],
            "options": asdict(options)}  # fmt: skip
    depth_net, depth_metrics = train_depth(train, held_out, options, depth_config)
    print("predicting depth for stage 2", file=sys.stderr)
    predicted = predict_depth(depth_net, train.voxels), predict_depth(depth_net, held_out.voxels)
    path_net, path_metrics = train_path(train, predicted[0], held_out, predicted[1], options, path_config)
    digest = dataset_sha256(train.samples)
    made = provenance(True, options.seed, options.depth_epochs, digest, depth_metrics, data)
    depth_out, path_out = out / "depth.onnx", out / "path.onnx"
    _, depth_parity = export_checked(depth_net, (depth_config.bins, depth_config.input_height,
                                                 depth_config.input_width), depth_contract(depth_config, made),
                                     depth_out)  # fmt: skip
    made = provenance(True, options.seed, options.path_epochs, digest, path_metrics, data)
    shape = (1, path_config.input_height, path_config.input_width)
    _, path_parity = export_checked(path_net, shape, path_contract(path_config, made), path_out)
    return EventModels(depth_out, path_out, depth_metrics, path_metrics, (depth_parity, path_parity))
