"""`navrun dataset ...`: the data preparation of the seed papers, on dataset folders."""

import argparse
import json
from pathlib import Path

import cv2
import numpy as np

from export.contracts import default_preprocess, steering_table
from export.data import (
    DatasetError,
    Sample,
    balance_small_angles,
    channel_stats,
    frame_format,
    load_depth,
    load_image,
    read_dataset,
    reject_blurry,
    subsample,
    synthesize_rotations,
    write_dataset,
)
from export.models import ARCHITECTURES, config_for
from export.recording_dataset import Rules, open_recordings, provenance, samples_from_recordings
from export.sim_dataset import make_sim_dataset
from profiles import Profile, load_profile
from runtime.contract import ImagePreprocess
from runtime.preprocess import preprocessor_for
from sim.ray_tasks import RAY_HELP
from sim.seeds import parse_seeds
from sim.style import STYLE_CHOICES, load_style

SIM_HELP = "record training frames in the simulated world: the expert, with perturbations (docs/sim.md)"

FROM_RECORDING_HELP = "turn --record's drives (teleop or autonomous) into a training folder (docs/own-robot.md)"

HELP = "prepare datasets: sim, from-recording, sharpness, subsample, synthesize, stats, preview, balance"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    tools = parser.add_subparsers(dest="tool", required=True)

    def tool(name: str, help_text: str, out: bool = True) -> argparse.ArgumentParser:
        sub = tools.add_parser(name, help=help_text, description=help_text)
        sub.add_argument("--in", dest="source", type=Path, required=True, help="dataset folder with labels.csv")
        if out:
            sub.add_argument("--out", type=Path, required=True, help="folder for the new labels.csv")
        sub.add_argument("--seed", type=int, default=0)
        return sub

    sim = tools.add_parser("sim", help=SIM_HELP, description=SIM_HELP)
    sim.add_argument(
        "--profile",
        required=True,
        help="a bundled profile (spherical, scooter, maze, event, goal) or a profile .toml with a [world]",
    )
    sim.add_argument(
        "--seeds", required=True, help="training course seeds, e.g. 100..139 (keep them apart from eval seeds)"
    )
    sim.add_argument("--out", type=Path, required=True, help="folder for frames/, labels.csv and dataset.json")
    sim.add_argument("--style", default="default", help=STYLE_CHOICES + " (docs/sim.md)")
    sim.add_argument("--every", type=int, help="keep every Nth frame (default: 10 frames per second)")
    sim.add_argument("--max-offset", type=int, help="largest perturbation in classes (default 2 spherical, 4 scooter)")
    sim.add_argument("--per-frame", type=int, default=1, help="spherical: rotated copies per frame (default 1)")
    sim.add_argument(
        "--driver",
        type=Path,
        action="append",
        default=[],
        help="a trained ONNX model drives and the expert labels (DAgger); a pipeline's models: once each, in order",
    )
    sim.add_argument("--length", type=float, help="course length in metres (default: the world's own)")
    sim.add_argument("--jobs", type=int, default=1, help="courses recorded at once, the same frames (default 1)")
    sim.add_argument("--ray", nargs="?", const="", metavar="ADDRESS", help=RAY_HELP)
    sim.add_argument("--seed", type=int, default=0, help="seed of the perturbations and the post-processing")
    recorded = tools.add_parser("from-recording", help=FROM_RECORDING_HELP, description=FROM_RECORDING_HELP)
    recorded.add_argument("recordings", nargs="+", type=Path, metavar="DRIVE.mcap", help="--record's files")
    recorded.add_argument("--out", type=Path, required=True, help="folder for frames/, labels.csv and dataset.json")
    recorded.add_argument(
        "--min-speed", type=float, default=Rules.min_speed_mps, help="m/s below which the robot stands still"
    )
    recorded.add_argument(
        "--after-stop", type=float, default=Rules.after_stop_s, help="seconds after a safe stop left out"
    )
    recorded.add_argument("--sharpness", action="store_true", help="then reject blurry frames, 1 s groups (eq. 4-5)")
    recorded.add_argument("--fps-out", type=float, help="then keep this many random frames per second")
    recorded.add_argument("--balance", action="store_true", help="then discard excess small-angle frames")
    recorded.add_argument("--small-deg", type=float, default=1.0, help="with --balance: |steering| counted as small")
    recorded.add_argument("--seed", type=int, default=0)
    sharp = tool("sharpness", "reject blurry frames by temporal relative sharpness (eq. 4-5)")
    sharp.add_argument("--group", type=int, default=60, help="frames compared together (default 60: 1 s at 60 fps)")
    sharp.add_argument("--threshold", type=float, default=0.9, help="keep frames at least this x average (0.9)")
    sub = tool("subsample", "keep N random frames per second of each sequence")
    sub.add_argument("--fps-in", type=float, required=True)
    sub.add_argument("--fps-out", type=float, default=2.0, help="frames kept per second (default 2)")
    syn = tool("synthesize", "rotation label synthesis for upward fisheye frames")
    syn.add_argument("--classes", type=int, default=7, help="2K+1 heading classes (3, 5 or 7; default 7)")
    syn.add_argument("--per-frame", type=int, default=4, help="rotated copies per frame (default 4)")
    syn.add_argument("--spread", type=float, default=1.0, help="std of the offset, in class steps (default 1)")
    stats = tool("stats", "per-channel mean/std after resize and YUV, outside the sky mask", out=False)
    stats.add_argument("--arch", choices=ARCHITECTURES[:3], default="model2")
    preview = tool("preview", "write what the network sees: masked YUV, or clipped and scaled depth")
    preview.add_argument("--arch", choices=ARCHITECTURES, required=True)
    preview.add_argument("--limit", type=int, default=20, help="frames to write (default 20)")
    balance = tool("balance", "discard excess small-angle frames (as in 'Self-Balancing Steering')")
    balance.add_argument("--arch", choices=ARCHITECTURES, default="scooter")
    balance.add_argument("--classes", type=int)
    balance.add_argument("--small-deg", type=float, default=1.0, help="|steering| counted as small (default 1)")


def run(args: argparse.Namespace) -> int:
    if args.tool == "sim":
        return _simulated(args)
    if args.tool == "from-recording":
        return _from_recordings(args)
    samples = read_dataset(args.source)
    if args.tool == "sharpness":
        kept, _ = reject_blurry(samples, args.group, args.threshold)
        return _written(args.out, kept, len(samples))
    if args.tool == "subsample":
        return _written(args.out, subsample(samples, args.fps_in, args.fps_out, args.seed), len(samples))
    if args.tool == "synthesize":
        k = (config_for("model2", args.classes).classes - 1) // 2
        made = synthesize_rotations(samples, args.out, k, args.per_frame, args.spread, args.seed)
        return _written(args.out, made, len(samples))
    if args.tool == "balance":
        table = steering_table(config_for(args.arch, args.classes))
        return _written(args.out, balance_small_angles(samples, table, args.small_deg, args.seed), len(samples))
    if args.tool == "stats":
        spec = default_preprocess(config_for(args.arch))
        if not isinstance(spec, ImagePreprocess):
            raise ValueError(f"stats are per colour channel; {args.arch} takes depth")
        mean, std = channel_stats((load_image(s.frame) for s in samples), spec)
        print(json.dumps({"color": spec.color, "mean": mean, "std": std, "frames": len(samples)}))
        return 0
    return _preview(args, samples)


def _simulated(args: argparse.Namespace) -> int:
    if args.every is not None and args.every < 1:
        raise ValueError(f"--every must be at least 1, got {args.every}")
    final, recorded = make_sim_dataset(
        load_profile(args.profile),
        load_style(args.style),
        parse_seeds(args.seeds),
        args.out,
        every=args.every,
        max_offset=args.max_offset,
        per_frame=args.per_frame,
        seed=args.seed,
        length_m=args.length,
        driver=args.driver,
        jobs=args.jobs,
        ray_address=args.ray,
    )
    print(f"wrote {args.out / 'labels.csv'}: {len(final)} frames from {recorded}")
    return 0


def _from_recordings(args: argparse.Namespace) -> int:
    if args.min_speed < 0 or args.after_stop < 0:
        raise ValueError("--min-speed and --after-stop must be 0 or more")
    rules = Rules(args.min_speed, args.after_stop)
    recordings = open_recordings(args.recordings)
    _refuse_cuts_of_event_drives(args, recordings[0].profile)
    built = samples_from_recordings(recordings, args.out, rules)
    samples, rate = built.samples, built.profile.rate_hz
    depth = not built.profile.camera.frame_format.colour
    steps: dict[str, object] = {}
    if args.sharpness:
        samples, _ = reject_blurry(samples, max(2, round(rate)), 0.9, load_depth if depth else load_image)
        steps["sharpness"] = {"group": max(2, round(rate)), "threshold": 0.9, "kept": len(samples)}
    if args.fps_out is not None:
        samples = subsample(samples, rate, args.fps_out, args.seed)
        steps["subsample"] = {"fps_in": rate, "fps_out": args.fps_out, "kept": len(samples)}
    if args.balance:
        samples = balance_small_angles(samples, built.profile.steering.classes_deg, args.small_deg, args.seed)
        steps["balance"] = {"small_deg": args.small_deg, "kept": len(samples)}
    if not samples:
        raise DatasetError(f"no frame of {len(args.recordings)} recording(s) was driven: {dict(built.counts)}")
    built.samples = samples
    write_dataset(args.out, samples)
    info = provenance(built, rules, steps)
    (args.out / "dataset.json").write_text(json.dumps(info, indent=2) + "\n", encoding="utf-8")
    left = ", ".join(f"{n} {why}" for why, n in info["left_out"].items()) or "none"
    print(f"wrote {args.out / 'labels.csv'}: {len(samples)} frames of {info['frames_seen']} (left out: {left})")
    return 0


def _refuse_cuts_of_event_drives(args: argparse.Namespace, profile: Profile) -> None:
    """The event profile's path stage learns a route from whole drives in tick order, its memory
    carried from tick to tick: thinning them out would teach it a route it never drove."""
    steps = [flag for flag, asked in (("--sharpness", args.sharpness), ("--fps-out", args.fps_out is not None),
                                      ("--balance", args.balance)) if asked]  # fmt: skip
    if steps and profile.camera.frame_format.events:
        raise DatasetError(
            f"{', '.join(steps)}: an event camera's drives are kept whole, in tick order, for the path stage's memory"
        )


def _written(out: Path, samples: list[Sample], total: int) -> int:
    count = write_dataset(out, samples)
    print(f"wrote {out / 'labels.csv'}: {count} frames from {total}")
    return 0


def _preview(args: argparse.Namespace, samples: list[Sample]) -> int:
    spec = default_preprocess(config_for(args.arch))
    depth = not isinstance(spec, ImagePreprocess)
    preprocessor = preprocessor_for(spec, frame_format(samples[0].frame))
    args.out.mkdir(parents=True, exist_ok=True)
    for index, sample in enumerate(samples[: args.limit]):
        tensor = preprocessor(load_depth(sample.frame) if depth else load_image(sample.frame))[0]
        # Map the network's input range to 0..255 for the eye: [0, 1] depth, or +-3 std.
        view = tensor[0] if depth else np.clip((tensor.transpose(1, 2, 0) + 3) / 6, 0, 1)
        cv2.imwrite(str(args.out / f"{index:04d}_class{sample.label}.png"), (view * 255).astype(np.uint8))
    print(f"wrote {min(len(samples), args.limit)} previews to {args.out}")
    return 0
