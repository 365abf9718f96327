"""`navrun export`: an ONNX file with its contract, from a training checkpoint or a fresh init."""

import argparse
import sys
from pathlib import Path

from export.contracts import default_preprocess, make_contract
from export.data import read_dataset
from export.models import ARCHITECTURES, Config, build_model, config_for, input_shape
from export.onnx_export import export_checked
from export.quantize import make_variant
from export.train import export_checkpoint
from profiles import load_profile
from profiles.schema import DepthPreprocess, ImagePreprocess

HELP = "export a network to ONNX with its model contract (parity-checked; optional INT8/FP16 variants)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--checkpoint", type=Path, help="a checkpoint.pt written by 'navrun train'")
    source.add_argument("--untrained", action="store_true", help="fresh weights; the contract says untrained")
    parser.add_argument("--arch", choices=ARCHITECTURES, help="architecture (with --untrained)")
    parser.add_argument("--classes", type=int, help="output classes (spherical: 3, 5 or 7; default 7 / 11)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the fresh weights (with --untrained)")
    parser.add_argument(
        "--profile", help="with --untrained: the profile the model is for, whose preprocessing its contract takes"
    )
    parser.add_argument("--out", type=Path, required=True, help="the .onnx file to write")
    parser.add_argument("--int8", type=Path, metavar="CALIB_DIR", help="also write OUT.int8.onnx, calibrated here")
    parser.add_argument("--fp16", action="store_true", help="also write OUT.fp16.onnx (for GPU providers)")
    parser.add_argument("--holdout", type=Path, metavar="DIR", help="held-out dataset the variants are judged on")


def profile_preprocess(profile_ref: str, config: Config) -> ImagePreprocess | DepthPreprocess:
    """The profile's preprocessing, for a network whose input it fits; raises ValueError if not."""
    profile = load_profile(profile_ref)
    preprocess = profile.preprocess
    expected = default_preprocess(config)
    if type(preprocess) is not type(expected) or (preprocess.width, preprocess.height) != (
        expected.width,
        expected.height,
    ):
        raise ValueError(
            f"profile {profile.name} preprocesses to {preprocess.kind} {preprocess.width}x{preprocess.height}, "
            f"and this network takes {expected.kind} {expected.width}x{expected.height}"
        )
    return preprocess


def run(args: argparse.Namespace) -> int:
    if args.untrained and not args.arch:
        raise ValueError("--untrained needs --arch")
    if args.checkpoint and (args.arch or args.classes or args.profile):
        raise ValueError("--arch, --classes and --profile come from the checkpoint's training; drop them")
    if (args.int8 or args.fp16) and not args.holdout:
        raise ValueError("--int8 and --fp16 need --holdout DIR, a labelled dataset to compare against FP32")
    holdout = read_dataset(args.holdout) if args.holdout else []
    calibration = read_dataset(args.int8) if args.int8 else []
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if args.untrained:
        import torch

        torch.manual_seed(args.seed)
        config = config_for(args.arch, args.classes)
        preprocess = default_preprocess(config) if args.profile is None else profile_preprocess(args.profile, config)
        contract = make_contract(args.arch, config, preprocess, trained=False, seed=args.seed, epochs=0)
        _, parity = export_checked(build_model(config), input_shape(config), contract, args.out)
    else:
        _, parity = export_checkpoint(args.checkpoint, args.out)
    print(
        f"wrote {args.out}: parity on {parity.samples} random inputs, max |logit diff| {parity.max_abs_diff:.1e}, "
        f"argmax agreement {parity.agreement}"
    )
    if args.untrained:
        print("note: untrained weights; the model contract records provenance.trained = false", file=sys.stderr)
    for kind, wanted in (("int8", args.int8), ("fp16", args.fp16)):
        if wanted:
            out = args.out.with_suffix(f".{kind}.onnx")
            report = make_variant(args.out, out, kind, holdout, calibration or None)
            print(f"wrote {out}: {report.summary()}")
    return 0
