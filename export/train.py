"""Training loop. Defaults follow "Uncalibrated Spherical Images": Adagrad, learning rate 1e-4 (Model 1)
or 1e-5 (Model 2) divided by 10 when the validation loss stops falling, mini-batches of 10
shuffled every epoch, and a train/validation split by recording."""

import itertools
import os
import random
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import onnx
import torch
from torch import nn
from tqdm import tqdm

from export.augment import NO_AUGMENTATION, Augmentation, BatchAugmenter
from export.contracts import default_preprocess, make_contract
from export.data import (
    Sample,
    channel_stats,
    dataset_sha256,
    frame_format,
    load_depth,
    load_image,
    split_by_sequence,
)
from export.models import (
    Config,
    SphericalConfig,
    build_model,
    channels_last,
    config_for,
    input_shape,
    takes_previous_command,
)
from export.onnx_export import ParityResult, export_checked
from profiles.schema import Standardise
from runtime.contract import DepthPreprocess, ImagePreprocess, preprocess_from_dict
from runtime.preprocess import preprocessor_for

TRAIN_ACCURACY_FRAMES = 5000  # the final training accuracy's sample of the training frames

# Learning rates the paper gives (Model 1, Model 2); the others reuse Model 1's.
DEFAULT_LR = {
    "giusti": 1e-4,
    "model1": 1e-4,
    "model2": 1e-5,
    "scooter": 1e-4,
    "scooter_command": 1e-4,
    "maze": 1e-3,
    "maze_command": 1e-3,
}


@dataclass
class TrainOptions:
    arch: str
    classes: int | None = None
    epochs: int = 30
    batch_size: int = 10
    lr: float | None = None  # None: DEFAULT_LR[arch]
    plateau_patience: int = 2  # epochs without a lower validation loss before lr /= 10
    val_fraction: float = 0.25
    seed: int = 0
    augmentation: Augmentation = NO_AUGMENTATION  # export/augment.py
    standardise: Standardise = "dataset"  # a colour input's normalisation (profiles/schema.py)
    mask_radius_px: int | None = None  # a fisheye input's sky disc; None: the paper's (export/contracts.py)
    lens_radius_px: int | None = None  # the circle a fisheye's image fills; None: the whole square

    @classmethod
    def from_saved(cls, saved: dict[str, Any]) -> "TrainOptions":
        """The options as a checkpoint stores them (asdict)."""
        return cls(**{**saved, "augmentation": Augmentation(**saved["augmentation"])})


@dataclass
class EpochResult:
    epoch: int
    lr: float
    train_loss: float
    train_acc: float
    val_loss: float
    val_acc: float

    def line(self) -> str:
        return (
            f"epoch {self.epoch:3d}  lr {self.lr:.1e}  train loss {self.train_loss:.4f} acc {self.train_acc:.3f}"
            f"  val loss {self.val_loss:.4f} acc {self.val_acc:.3f}"
        )


@dataclass
class TrainResult:
    history: list[EpochResult] = field(default_factory=list)
    confusion: list[list[int]] = field(default_factory=list)
    onnx_path: Path | None = None
    checkpoint_path: Path | None = None
    parity: ParityResult | None = None


def preprocess_all(samples: list[Sample], spec: ImagePreprocess | DepthPreprocess) -> np.ndarray:
    """Every frame through the runtime's own preprocessing, so training sees what driving will. A
    thread per CPU, each with a preprocessor of its own: decoding and OpenCV's calls release the GIL."""
    stored = frame_format(samples[0].frame)
    load = load_depth if isinstance(spec, DepthPreprocess) else load_image
    workers = min(len(os.sched_getaffinity(0)), len(samples))
    bounds = np.linspace(0, len(samples), workers + 1).astype(int)
    with tqdm(
        total=len(samples), desc="preprocessing", unit="frame", leave=False, file=sys.stderr, disable=None
    ) as bar:

        def run(part: list[Sample]) -> list[np.ndarray]:
            preprocessor = preprocessor_for(spec, stored)
            frames = []
            for sample in part:
                frames.append(preprocessor(load(sample.frame)).copy())
                bar.update()
            return frames

        with ThreadPoolExecutor(workers) as pool:
            parts = pool.map(run, [samples[start:end] for start, end in itertools.pairwise(bounds)])
            return np.concatenate([frame for part in parts for frame in part])


def _seed_everything(seed: int) -> torch.Generator:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    return torch.Generator().manual_seed(seed)


def previous_one_hot(samples: list[Sample], classes: int) -> torch.Tensor:
    """The previous command of each sample as the runtime feeds it: one-hot, all zeros for none."""
    index = torch.tensor([s.previous for s in samples])
    if not all(-1 <= s.previous < classes for s in samples):
        raise ValueError(f"previous commands must be in -1..{classes - 1}, got {sorted(set(index.tolist()))}")
    return nn.functional.one_hot(index.clamp(min=0), classes).float() * (index >= 0)[:, None]


@dataclass
class _Frames:
    """One side of the split as the network takes it: the preprocessed frames, their labels, and the
    extra inputs beside the frame in the network's argument order."""

    x: torch.Tensor
    y: torch.Tensor
    extra: list[torch.Tensor]

    @classmethod
    def of(cls, samples: list[Sample], preprocess: ImagePreprocess | DepthPreprocess, config: Config) -> "_Frames":
        commanded = takes_previous_command(config)
        return cls(
            torch.from_numpy(preprocess_all(samples, preprocess)),
            torch.tensor([s.label for s in samples]),
            [previous_one_hot(samples, config.classes)] if commanded else [],
        )

    def __len__(self) -> int:
        return len(self.x)

    def __getitem__(self, index: torch.Tensor | slice) -> "_Frames":
        return _Frames(self.x[index], self.y[index], [e[index] for e in self.extra])


def _check_same_network(checkpoint: dict[str, Any], options: TrainOptions, path: Path | None) -> None:
    saved = TrainOptions.from_saved(checkpoint["options"])
    if options.arch != saved.arch or options.classes not in (None, saved.classes):
        classes = config_for(saved.arch, saved.classes).classes
        raise ValueError(f"{path} is a {saved.arch} run with {classes} classes; train it as that")


def _resumed_options(state: dict[str, Any], options: TrainOptions, digest: str, resume: Path) -> TrainOptions:
    if state["dataset_sha256"] != digest:
        raise ValueError(f"{resume} was trained on other data (dataset hash differs); cannot resume")
    _check_same_network(state, options, resume)
    # The run's own options win, so a resumed run is the same run; only the epoch count grows.
    return replace(TrainOptions.from_saved(state["options"]), epochs=options.epochs)


def _check_trainable(samples: list[Sample], options: TrainOptions, config: Config) -> None:
    """Refuse, before any frame is preprocessed, what this network cannot be trained on or with."""
    classes = config.classes
    bad = sorted({s.label for s in samples if not 0 <= s.label < classes})
    if bad:
        raise ValueError(f"labels {bad} are outside 0..{classes - 1} for {options.arch} with {classes} classes")
    commanded = takes_previous_command(config)
    if commanded and options.augmentation.mirror:
        raise ValueError(f"{options.arch} takes the previous command, which a mirror would not follow")
    if not commanded and options.augmentation.hide_command:
        raise ValueError(f"{options.arch} takes no previous command to hide")


def _kept_preprocess(
    checkpoint: dict[str, Any], wanted: ImagePreprocess | DepthPreprocess, path: Path | None
) -> ImagePreprocess | DepthPreprocess:
    """The preprocessing a model began from was trained with, if it is the one these options ask for."""
    kept = preprocess_from_dict(checkpoint["preprocess"], str(path))
    if isinstance(kept, ImagePreprocess) and isinstance(wanted, ImagePreprocess):
        wanted = replace(wanted, mean=kept.mean, std=kept.std)
    if kept != wanted:
        raise ValueError(f"{path} was trained with other preprocessing than these options give; cannot start from it")
    return kept


def _training_preprocess(
    options: TrainOptions,
    config: Config,
    train_set: list[Sample],
    begun_from: dict[str, Any] | None,
    start: Path | None,
) -> ImagePreprocess | DepthPreprocess:
    """What the options ask for, with the mean and std of the training frames, or of the frames the
    model it starts from learnt."""
    preprocess = default_preprocess(
        config,
        standardise=options.standardise,
        mask_radius_px=options.mask_radius_px,
        lens_radius_px=options.lens_radius_px,
    )
    if begun_from is not None:
        return _kept_preprocess(begun_from, preprocess, start)
    if isinstance(preprocess, ImagePreprocess):
        mean, std = channel_stats((load_image(s.frame) for s in train_set), preprocess)
        return replace(preprocess, mean=mean, std=std)
    return preprocess


def _evaluate(model: nn.Module, frames: _Frames, classes: int) -> tuple[float, float, np.ndarray]:
    model.eval()
    with torch.no_grad():
        parts = (frames[i : i + 256] for i in range(0, len(frames), 256))
        logits = torch.cat([model(channels_last(part.x), *part.extra) for part in parts])
    loss = nn.functional.cross_entropy(logits, frames.y).item()
    predicted = logits.argmax(1)
    confusion = np.zeros((classes, classes), dtype=np.int64)
    np.add.at(confusion, (frames.y.numpy(), predicted.numpy()), 1)
    return loss, float((predicted == frames.y).float().mean()), confusion


@dataclass
class _Run:
    """The network and all that moves with it from epoch to epoch: what a checkpoint holds."""

    model: nn.Module
    optimizer: torch.optim.Optimizer
    scheduler: torch.optim.lr_scheduler.ReduceLROnPlateau
    generator: torch.Generator
    history: list[EpochResult] = field(default_factory=list)
    best: dict[str, Any] = field(default_factory=lambda: {"val_loss": float("inf"), "weights": None})
    epoch: int = 0

    def restore(self, state: dict[str, Any]) -> None:
        self.model.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.scheduler.load_state_dict(state["scheduler"])
        self.generator.set_state(state["generator"])
        self.history = [EpochResult(**e) for e in state["history"]]
        self.best = state["best"]
        self.epoch = state["epoch"]

    def checkpoint(
        self,
        options: TrainOptions,
        digest: str,
        dataset_info: dict[str, Any],
        preprocess: ImagePreprocess | DepthPreprocess,
    ) -> dict[str, Any]:
        return {
            "options": asdict(options),
            "epoch": self.epoch,
            "model": self.model.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "scheduler": self.scheduler.state_dict(),
            "generator": self.generator.get_state(),
            "history": [asdict(e) for e in self.history],
            "best": self.best,
            "dataset_sha256": digest,
            "dataset": dataset_info,
            "preprocess": asdict(preprocess),
        }


def _train_one_epoch(
    run: _Run, frames: _Frames, augment: BatchAugmenter, options: TrainOptions, skips_singles: bool
) -> tuple[float, float]:
    """The mean loss and the accuracy over the epoch's batches, as they were trained."""
    run.model.train()
    order = torch.randperm(len(frames), generator=run.generator)  # shuffled every epoch
    total_loss, correct = 0.0, 0
    bar = tqdm(
        range(0, len(order), options.batch_size),
        desc=f"epoch {run.epoch + 1}/{options.epochs}",
        unit="batch",
        leave=False,
        file=sys.stderr,
        disable=None,
    )
    for start in bar:
        index = order[start : start + options.batch_size]
        if len(index) < 2 and skips_singles:
            continue  # BatchNorm cannot train on a batch of one
        batch = frames[index]
        x, y = augment(batch.x, batch.y, run.generator)
        extra = [augment.hide_commands(e, run.generator) for e in batch.extra]  # the previous command
        logits = run.model(channels_last(x), *extra)
        loss = nn.functional.cross_entropy(logits, y)
        run.optimizer.zero_grad()
        loss.backward()
        run.optimizer.step()
        total_loss += loss.item() * len(index)
        correct += int((logits.argmax(1) == y).sum())
        bar.set_postfix(loss=f"{loss.item():.3f}")
    return total_loss / len(frames), correct / len(frames)


def _epoch(
    run: _Run, training: _Frames, validation: _Frames, augment: BatchAugmenter, options: TrainOptions, config: Config
) -> EpochResult:
    """Train one epoch, validate it, and keep its weights if its validation loss is the least yet."""
    skips_singles = isinstance(config, SphericalConfig) and config.variant == "model2"
    train_loss, train_acc = _train_one_epoch(run, training, augment, options, skips_singles)
    run.epoch += 1
    val_loss, val_acc, confusion = _evaluate(run.model, validation, config.classes)
    run.scheduler.step(val_loss)
    record = EpochResult(run.epoch, run.optimizer.param_groups[0]["lr"], train_loss, train_acc, val_loss, val_acc)
    run.history.append(record)
    if val_loss < run.best["val_loss"]:
        run.best = {
            "val_loss": val_loss,
            "val_acc": val_acc,
            "confusion": confusion.tolist(),
            "epoch": run.epoch,
            "weights": {k: v.clone() for k, v in run.model.state_dict().items()},
        }
    return record


def _final_metrics(
    run: _Run, training: _Frames, validation: _Frames, val_set: list[Sample], classes: int
) -> dict[str, Any]:
    """The metrics of the best weights, which are loaded into the network."""
    if run.best["weights"] is not None:
        run.model.load_state_dict(run.best["weights"])
    # Accuracy on an even spread of the training frames, not all of them: at the 2.9 ms a frame
    # measured for model2 on two cores, all 30 562 of the last spherical model's would take 1.5 min,
    # for a figure whose sampling error at 5 000 frames is about 0.005.
    spread = torch.from_numpy(
        np.unique(np.linspace(0, len(training) - 1, TRAIN_ACCURACY_FRAMES).round().astype(np.int64))
    )
    _, train_acc, _ = _evaluate(run.model, training[spread], classes)
    best = run.best
    if "confusion" in best:  # the best epoch's own validation, of the weights now loaded
        val_loss, val_acc, confusion = best["val_loss"], best["val_acc"], best["confusion"]
    else:  # no epoch was best (every validation loss NaN), or a checkpoint from before this field
        val_loss, val_acc, evaluated = _evaluate(run.model, validation, classes)
        confusion = evaluated.tolist()
    return {
        "train_accuracy": train_acc,
        "val_accuracy": val_acc,
        "val_loss": val_loss,
        "best_epoch": best.get("epoch"),
        "train_frames": len(training),
        "train_accuracy_frames": len(spread),
        "val_frames": len(validation),
        "val_sequences": sorted({s.sequence for s in val_set}),
        "confusion": confusion,
    }


def train(
    samples: list[Sample],
    options: TrainOptions,
    out: Path,
    resume: Path | None = None,
    dataset_info: dict[str, Any] | None = None,
    start: Path | None = None,
) -> TrainResult:
    """dataset_info: what made the samples (a dataset folder's dataset.json), for the contract.
    start: the checkpoint of a model before, on part of this data (a DAgger round's); the network
    starts from its best weights and keeps its preprocessing, the mean and std those weights learnt."""
    if resume and start:
        raise ValueError("resume continues a run, start begins one from another: give one of them")
    out.mkdir(parents=True, exist_ok=True)
    digest = dataset_sha256(samples)
    dataset_info = dict(dataset_info or {})
    state = torch.load(resume, weights_only=False) if resume else None
    begun_from = torch.load(start, weights_only=False) if start else None
    if begun_from is not None:
        _check_same_network(begun_from, options, start)
        dataset_info["started_from"] = {"dataset_sha256": begun_from["dataset_sha256"], "epochs": begun_from["epoch"]}
    if state is not None:
        options = _resumed_options(state, options, digest, resume)
    config = config_for(options.arch, options.classes)
    _check_trainable(samples, options, config)
    generator = _seed_everything(options.seed)
    train_set, val_set = split_by_sequence(samples, options.val_fraction, options.seed)
    preprocess = _training_preprocess(options, config, train_set, begun_from, start)
    training = _Frames.of(train_set, preprocess, config)
    validation = _Frames.of(val_set, preprocess, config)

    augment = BatchAugmenter(options.augmentation, preprocess, config.classes)
    model = build_model(config).to(memory_format=torch.channels_last)  # the layout of channels_last's batches
    if begun_from is not None:
        model.load_state_dict(begun_from["best"]["weights"] or begun_from["model"])
    optimizer = torch.optim.Adagrad(model.parameters(), lr=options.lr or DEFAULT_LR[options.arch])
    scheduler = torch.optim.lr_scheduler.ReduceLROnPlateau(optimizer, factor=0.1, patience=options.plateau_patience)
    run = _Run(model, optimizer, scheduler, generator)
    result = TrainResult(checkpoint_path=out / "checkpoint.pt")
    if state is not None:
        run.restore(state)
        torch.save(state, result.checkpoint_path)
    while run.epoch < options.epochs:
        record = _epoch(run, training, validation, augment, options, config)
        print(record.line(), file=sys.stderr)
        torch.save(run.checkpoint(options, digest, dataset_info, preprocess), result.checkpoint_path)

    metrics = _final_metrics(run, training, validation, val_set, config.classes)
    checkpoint = torch.load(result.checkpoint_path, weights_only=False)
    checkpoint["final_metrics"] = metrics
    torch.save(checkpoint, result.checkpoint_path)
    result.history, result.confusion = run.history, metrics["confusion"]
    result.onnx_path = out / "model.onnx"
    _, result.parity = export_checkpoint(result.checkpoint_path, result.onnx_path)
    return result


def export_checkpoint(checkpoint_path: Path, out: Path) -> tuple[onnx.ModelProto, ParityResult]:
    """The best weights of a training checkpoint as ONNX, with a trained contract."""
    state = torch.load(checkpoint_path, weights_only=False)
    options = TrainOptions.from_saved(state["options"])
    config = config_for(options.arch, options.classes)
    model = build_model(config)
    model.load_state_dict(state["best"]["weights"] or state["model"])
    preprocess = preprocess_from_dict(state["preprocess"], str(checkpoint_path))
    contract = make_contract(
        options.arch,
        config,
        preprocess,
        trained=True,
        seed=options.seed,
        epochs=state["epoch"],
        dataset_sha256=state["dataset_sha256"],
        metrics=state.get("final_metrics") or {"best_epoch": state["best"].get("epoch")},
        # How the frames were augmented is part of what the model was trained on.
        data={**state.get("dataset", {}), "augmentation": asdict(options.augmentation)},
    )
    return export_checked(model, input_shape(config), contract, out)
