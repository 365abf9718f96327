"""`navrun train`: train a seed network on a dataset folder; writes checkpoint.pt and model.onnx."""

import argparse
import json
from pathlib import Path
from typing import get_args

from export.augment import Augmentation
from export.data import DatasetError, read_dataset, split_by_sequence
from export.event_path_train import depth_stage_model, train_path_stage
from export.event_train import EventTrainOptions
from export.goal_data import pairs_from_dataset, require_goals
from export.goal_train import GoalTrainOptions, train_goal_model
from export.models import ARCHITECTURES
from export.train import DEFAULT_LR, TrainOptions, train
from profiles import load_profile
from profiles.schema import Standardise

HELP = "train a network on a dataset folder (frames + labels.csv); writes a checkpoint and the ONNX model"
GOAL_ARCH = "goal"
EVENT_PATH_ARCH = "event-path"


def _train_goal(args: argparse.Namespace) -> int:
    """The goal profile's network, on dataset folders of drives towards goal views (from-recording's)."""
    infos = [_dataset_info(folder, GOAL_ARCH) for folder in args.data]
    profile = load_profile(args.profile or infos[0]["profile"])
    goals = {name: folder / path for folder, info in zip(args.data, infos, strict=True)
             for name, path in info.get("goals", {}).items()}  # fmt: skip
    samples = [sample for folder in args.data for sample in read_dataset(folder)]
    require_goals(samples, goals)
    train_part, held_out_part = split_by_sequence(samples, args.val_fraction, args.seed)
    train_pairs, held_out_pairs = (pairs_from_dataset(part, goals, profile) for part in (train_part, held_out_part))
    options = GoalTrainOptions(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr or GoalTrainOptions.lr,
                               seed=args.seed, mirror=args.mirror)  # fmt: skip
    model = train_goal_model(train_pairs, held_out_pairs, profile, options, args.out, {"folders": infos})
    print(f"held-out accuracy {model.metrics['held_out_accuracy']:.3f} (best epoch {model.metrics['best_epoch']})")
    print(f"wrote {model.path}")
    return 0


def _train_event_path(args: argparse.Namespace) -> int:
    """The event profile's path stage, on recordings of the route driven (from-recording's)."""
    infos = [_dataset_info(folder, EVENT_PATH_ARCH) for folder in args.data]
    profile = load_profile(args.profile or infos[0]["profile"])
    depth_model = args.depth_model or depth_stage_model(profile)
    samples = [sample for folder in args.data for sample in read_dataset(folder)]
    options = EventTrainOptions(path_epochs=args.epochs, lr=args.lr or EventTrainOptions.lr, seed=args.seed)
    path, metrics, _ = train_path_stage(samples, profile, depth_model, options, args.val_fraction, args.out,
                                        {"folders": infos})  # fmt: skip
    print(f"held-out tick accuracy {metrics['held_out_accuracy']:.3f} (best epoch {metrics['best_epoch']}), "
          f"{metrics['drives']} drives trained on, {metrics['held_out_drives']} held out")  # fmt: skip
    print(f"wrote {path}: drive it with --model path={path}")
    return 0


def _dataset_info(folder: Path, arch: str) -> dict:
    path = folder / "dataset.json"
    if not path.is_file():
        raise DatasetError(f"{folder}: no dataset.json; --arch {arch} trains on `navrun dataset from-recording`'s")
    return json.loads(path.read_text(encoding="utf-8"))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--data", type=Path, action="append", required=True, help="dataset folder with labels.csv (repeatable)"
    )
    parser.add_argument(
        "--arch",
        choices=(*ARCHITECTURES, GOAL_ARCH, EVENT_PATH_ARCH),
        required=True,
        help=f"the network; {GOAL_ARCH}: the goal profile's, on drives towards goal views; {EVENT_PATH_ARCH}: "
        "the event profile's path stage, on drives of the route (docs/own-robot.md)",
    )
    parser.add_argument(
        "--profile", help=f"with --arch {GOAL_ARCH} or {EVENT_PATH_ARCH}: the profile (default: the dataset's)"
    )
    parser.add_argument(
        "--depth-model",
        type=Path,
        metavar="ONNX",
        help=f"with --arch {EVENT_PATH_ARCH}: the depth stage the path stage learns from (default: the profile's)",
    )
    parser.add_argument("--classes", type=int, help="output classes (spherical: 3, 5 or 7; default 7 / 11)")
    parser.add_argument("--out", type=Path, required=True, help="folder for checkpoint.pt and model.onnx")
    parser.add_argument("--epochs", type=int, default=30, help="total epochs, counting resumed ones (default 30)")
    parser.add_argument("--batch-size", type=int, default=10, help="mini-batch size (default 10)")
    lrs = ", ".join(f"{a} {lr:g}" for a, lr in DEFAULT_LR.items())
    parser.add_argument("--lr", type=float, help=f"Adagrad learning rate (default: {lrs})")
    parser.add_argument("--val-fraction", type=float, default=0.25, help="share of sequences held out (0.25)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--mirror", action="store_true", help="mirror half the frames left-right, with the mirrored class"
    )
    parser.add_argument(
        "--colour-jitter",
        type=float,
        nargs="?",
        const=1.0,
        default=0.0,
        metavar="SHARE",
        help="randomise hue, saturation and light of this share of the frames (YUV inputs; alone: all of them)",
    )
    parser.add_argument(
        "--hide-command",
        type=float,
        default=0.0,
        metavar="SHARE",
        help="feed no previous command for this share of the frames (networks that take one)",
    )
    parser.add_argument(
        "--standardise",
        choices=get_args(Standardise),
        default="dataset",
        help="normalise a colour input by the training set's mean and std (dataset, the default); each "
        "frame by its own first (frame); feed each pixel's contrast with the frame's ground (contrast, "
        "YUV inputs); or the frame's chroma on its own principal axes (chroma_axes, YUV inputs): docs/models.md",
    )
    parser.add_argument(
        "--mask-radius",
        type=int,
        metavar="PX",
        help="radius of the fisheye input's sky disc, in pixels of the network's input (default: "
        "floor(size/2)/2, as the code of 'Uncalibrated Spherical Images')",
    )
    parser.add_argument(
        "--lens-radius",
        type=int,
        metavar="PX",
        help="radius of the circle the fisheye's image fills, in pixels of the network's input: beyond it "
        "is blanked and left out of each frame's statistics (default: none, the whole square)",
    )
    parser.add_argument("--resume", type=Path, help="continue from this checkpoint.pt")
    parser.add_argument(
        "--start",
        type=Path,
        metavar="CHECKPOINT",
        help="begin from this checkpoint.pt's best weights and its preprocessing: a model before, on part of "
        "this data, such as a DAgger round's",
    )


def run(args: argparse.Namespace) -> int:
    if args.epochs < 1 or args.batch_size < 1:
        raise ValueError("--epochs and --batch-size must be at least 1")
    if not 0 < args.val_fraction < 1:
        raise ValueError("--val-fraction must be between 0 and 1")
    if args.arch == GOAL_ARCH:
        return _train_goal(args)
    if args.arch == EVENT_PATH_ARCH:
        return _train_event_path(args)
    options = TrainOptions(
        arch=args.arch,
        classes=args.classes,
        epochs=args.epochs,
        batch_size=args.batch_size,
        lr=args.lr,
        val_fraction=args.val_fraction,
        seed=args.seed,
        augmentation=Augmentation(args.mirror, args.colour_jitter, args.hide_command),
        standardise=args.standardise,
        mask_radius_px=args.mask_radius,
        lens_radius_px=args.lens_radius,
    )
    samples = [sample for folder in args.data for sample in read_dataset(folder)]
    infos = [
        json.loads((f / "dataset.json").read_text(encoding="utf-8"))
        for f in args.data
        if (f / "dataset.json").is_file()
    ]
    info = {"folders": infos} if infos else None
    result = train(samples, options, args.out, resume=args.resume, dataset_info=info, start=args.start)
    last = result.history[-1]
    print(f"train accuracy {last.train_acc:.3f}, validation accuracy {last.val_acc:.3f} (last epoch)")
    print("validation confusion matrix (rows: true class, columns: predicted):")
    for index, row in enumerate(result.confusion):
        print(f"  {index:2d} | " + " ".join(f"{n:5d}" for n in row))
    print(f"wrote {result.checkpoint_path} and {result.onnx_path}")
    return 0
