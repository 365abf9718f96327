"""The own-robot loop of docs/own-robot.md, end to end in the simulated world, with the world's
expert as the operator at the page: drive by hand while recording, turn the drives into a dataset,
train on it, see where the new model differs on a drive, and evaluate it on unseen courses.

    python tools/teleop_recipe.py --profile scooter --seeds 100..119 --out runs/teleop
    python tools/teleop_recipe.py --profile event --out runs/teach   # the route, taught by hand

For the event profile the drives teach its route (12 repeats of it, as its own recipe's), and
`navrun train --arch event-path` trains the path stage on them, behind the profile's depth stage.

Every step is the navrun command a user runs (printed as it starts); each drive is a real-time
`navrun teleop --sim-operator` session on one training course, JOBS at once. Writes OUT/recipe.json
with each step's wall time and the evaluation's summary.
"""

import argparse
import json
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from sim.seeds import parse_seeds

NAVRUN = str(Path(sys.executable).with_name("navrun"))
ARCH = {"scooter": "scooter", "spherical": "model2", "event": "event-path"}
EVENT_DEFAULTS = ("100..109,190,191", "0..19", 10)  # the route's teach drives (two held out), repeats, epochs


def step(name: str, command: list[str], times: dict[str, float]) -> None:
    print(f"== {name}: {' '.join(command)}", flush=True)
    began = time.monotonic()
    subprocess.run(command, check=True)
    times[name] = round((time.monotonic() - began) / 60, 2)


def drive(profile: str, seed: int, drives: Path) -> dict[str, Any]:
    report = drives / f"{profile}-{seed}.json"
    command = [NAVRUN, "teleop", "--profile", profile, "--sim", "--sim-seed", str(seed), "--web", "0"]
    command += ["--sim-operator", "--record", str(drives / f"{profile}-{seed}.mcap"), "--quiet"]
    subprocess.run([*command, "--report", str(report)], check=True, capture_output=True, text=True)
    sim = json.loads(report.read_text())["sim"]
    print(f"   seed {seed}: {sim['result']}, {sim['distance_m']} m in {sim['time_s']} s", flush=True)
    return sim


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--profile", default="scooter", choices=sorted(ARCH))
    parser.add_argument("--seeds", help="training courses to drive by hand (default 100..119; event: its route's 12)")
    parser.add_argument("--eval-seeds", help="unseen courses to evaluate on (default 0..9; event: repeats 0..19)")
    parser.add_argument("--epochs", type=int, help="default 30; event: 10")
    parser.add_argument("--jobs", type=int, default=2, help="drives at once (default 2)")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    seeds, eval_seeds, epochs = EVENT_DEFAULTS if args.profile == "event" else ("100..119", "0..9", 30)
    args.seeds, args.eval_seeds, args.epochs = args.seeds or seeds, args.eval_seeds or eval_seeds, args.epochs or epochs
    drives, data, model = args.out / "drives", args.out / "data", args.out / "model"
    drives.mkdir(parents=True, exist_ok=True)
    times: dict[str, float] = {}
    seeds = parse_seeds(args.seeds)
    print(f"== drive by hand: {len(seeds)} courses, {args.jobs} at once", flush=True)
    began = time.monotonic()
    with ThreadPoolExecutor(args.jobs) as pool:
        driven = list(pool.map(lambda seed: drive(args.profile, seed, drives), seeds))
    times["drives"] = round((time.monotonic() - began) / 60, 2)
    recordings = sorted(str(p) for p in drives.glob("*.mcap"))
    step("dataset", [NAVRUN, "dataset", "from-recording", *recordings, "--out", str(data)], times)
    train = [NAVRUN, "train", "--data", str(data), "--arch", ARCH[args.profile], "--out", str(model)]
    train += ["--epochs", str(args.epochs)]
    if args.profile == "event":  # the path stage alone, Adam as its recipe; the profile's depth stage
        step("train", train, times)
        onnx = f"path={model / 'path.onnx'}"
    else:
        step("train", [*train, "--batch-size", "64", "--lr", "0.01"], times)
        onnx = str(model / "model.onnx")
    step("replay", [NAVRUN, "replay", recordings[0], "--model", onnx], times)
    evaluation = args.out / "eval"
    evaluate = [NAVRUN, "eval", "--profile", args.profile, "--model", onnx, "--seeds", args.eval_seeds]
    step("eval", [*evaluate, "--out", str(evaluation)], times)
    summary = json.loads((evaluation / "summary.json").read_text())
    recipe = {
        "profile": args.profile,
        "seeds": args.seeds,
        "driven_s": round(sum(s["time_s"] for s in driven), 1),
        "driven_m": round(sum(s["distance_m"] for s in driven), 1),
        "dataset": json.loads((data / "dataset.json").read_text())["samples"],
        "minutes": times,
        "eval": summary,
    }
    (args.out / "recipe.json").write_text(json.dumps(recipe, indent=2) + "\n")
    print(json.dumps({k: v for k, v in recipe.items() if k != "eval"}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
