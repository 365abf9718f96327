"""`navrun eval`: drive many simulated courses with the real loop, and score them.

Each course is one `navrun --profile P --sim --lockstep` run in its own process, so what is scored
is exactly what a user runs: the real loop, the real serial protocol, the world's own referee.
`--compare A B` drives two models (or profiles) on the same seeds and tests them pair by pair
(sim/paired.py); `--ray` drives the courses on a Ray cluster instead of this machine
(sim/ray_courses.py).
"""

import argparse
import json
import sys
import threading
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from profiles import Profile, load_profile
from runtime.pipeline import load_pipeline, split_model_argument
from sim.course_run import Course, drive_course
from sim.eval_figure import draw_summary_figure
from sim.intervals import bootstrap_mean_interval, wilson_interval
from sim.paired import format_comparison, paired_comparison
from sim.ray_courses import drive_on_ray
from sim.ray_tasks import RAY_HELP
from sim.seeds import parse_seeds
from sim.style import STYLE_CHOICES, load_style

HELP = "drive simulated courses with the real loop; prints a table and the mean completion"


@dataclass(frozen=True)
class Contender:
    """What one evaluation drives: a profile, with its own model or --model's."""

    profile_arg: str  # as given: a bundled name or a .toml
    profile: Profile
    model: str | None
    label: str  # its name in tables and its folder under a comparison's


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--profile",
        help="a bundled profile (spherical, scooter, maze, event, goal) or a profile .toml with a [world]",
    )
    parser.add_argument("--seeds", default="0..19", help="course seeds, e.g. 0..19 (default), never trained on")
    parser.add_argument("--style", default="default", help=STYLE_CHOICES)
    parser.add_argument("--jobs", type=int, default=1, help="courses driven at once (default 1)")
    parser.add_argument("--model", help="ONNX model, instead of the profile's; of a pipeline, NAME=FILE replaces one")
    parser.add_argument(
        "--compare",
        nargs=2,
        metavar=("A", "B"),
        help="drive two models of --profile (FILE.onnx or NAME=FILE), or two profiles, on the same seeds and "
        "test them pair by pair (exact McNemar)",
    )
    parser.add_argument(
        "--ray",
        nargs="?",
        const="",
        metavar="ADDRESS",
        help=RAY_HELP,
    )
    parser.add_argument("--sim-length", type=float, help="course length in metres (default: the world's own)")
    parser.add_argument(
        "--out", type=Path, help="folder for summary.json, reports and maps (default eval-P-STYLE, or compare-P-STYLE)"
    )


def run(args: argparse.Namespace) -> int:
    contenders = _contenders(args)
    load_style(args.style)  # a bad style is one line now, not one per course
    seeds = parse_seeds(args.seeds)
    if args.jobs < 1:
        raise ValueError(f"--jobs must be at least 1, got {args.jobs}")
    comparing = len(contenders) == 2
    first = contenders[0].profile.name
    out = args.out or Path(f"{'compare' if comparing else 'eval'}-{first}-{Path(args.style).stem}")
    folders = [out / c.label if comparing else out for c in contenders]
    courses = [
        (Course(c.profile_arg, args.style, c.model, args.sim_length, seed), folder)
        for c, folder in zip(contenders, folders, strict=True)
        for seed in seeds
    ]
    for folder in folders:
        folder.mkdir(parents=True, exist_ok=True)
    progress = Progress(len(courses), sys.stderr)
    rows = _drive_all(courses, args.jobs, args.ray, progress)
    progress.close()
    summaries = []
    for index, (contender, folder) in enumerate(zip(contenders, folders, strict=True)):
        own = rows[index * len(seeds) : (index + 1) * len(seeds)]
        summaries.append(_write_evaluation(contender, args.style, own, folder))
    if comparing:
        comparison = paired_comparison(*summaries)
        (out / "compare.json").write_text(json.dumps(comparison, indent=2), encoding="utf-8")
        print(format_comparison(comparison, *summaries))
        print(f"wrote {out / 'compare.json'}, and each evaluation in {folders[0]}/ and {folders[1]}/")
    return 0 if all(row["report"] is not None for row in rows) else 1


def _contenders(args: argparse.Namespace) -> list[Contender]:
    """The one evaluation asked for, or --compare's two; each model checked here, once, through
    the loader that drives it, since else every course would fail on its own."""
    if args.compare is None:
        if args.profile is None:
            raise ValueError("--profile is needed (or --compare A B with two profiles)")
        profile = load_profile(args.profile)
        if args.model:
            load_pipeline(profile, args.model)
        return [Contender(args.profile, profile, args.model, profile.name)]
    if args.model:
        raise ValueError("--compare A B names both models; it takes no --model")
    sides = []
    for side in args.compare:
        if side.endswith(".onnx") or "=" in side:
            if args.profile is None:
                raise ValueError(f"--compare {side}: a model needs --profile, the profile it drives")
            profile = load_profile(args.profile)
            load_pipeline(profile, side)
            sides.append(Contender(args.profile, profile, side, Path(split_model_argument(side)[1]).stem))
        else:
            profile = load_profile(side)
            sides.append(Contender(side, profile, None, profile.name))
    if args.profile is not None and all(side.model is None for side in sides):
        raise ValueError("--compare A B of two profiles takes no --profile: each profile drives its own model")
    if sides[0].label == sides[1].label:  # two files of one name, from two folders
        sides = [Contender(c.profile_arg, c.profile, c.model, f"{c.label}-{n}") for n, c in enumerate(sides, 1)]
    return sides


def _drive_all(
    courses: Sequence[tuple[Course, Path]], jobs: int, ray_address: str | None, progress: "Progress"
) -> list[dict[str, Any]]:
    """Every course's row, in the order given."""
    if ray_address is not None:
        return drive_on_ray(courses, ray_address, progress.done)
    with ThreadPoolExecutor(jobs) as pool:
        return list(pool.map(lambda item: progress.done(drive_course(*item)), courses))


def _write_evaluation(contender: Contender, style: str, rows: list[dict[str, Any]], out: Path) -> dict[str, Any]:
    """Its summary.json and figure, from the courses' rows; each course's world drew its own map."""
    summary = _summary(contender, style, rows)
    (out / "summary.json").write_text(json.dumps(summary, indent=2), encoding="utf-8")
    draw_summary_figure(summary, out, out / "summary.png")
    print(format_table(summary))
    print(f"wrote {out / 'summary.json'}, {out / 'summary.png'} and a map per course in {out}/")
    return summary


def _summary(contender: Contender, style: str, rows: list[dict[str, Any]]) -> dict[str, Any]:
    courses = []
    for row in rows:
        report = row["report"]
        if report is None or "result" not in report.get("sim", {}):
            courses.append({"seed": row["seed"], "result": "no_report", "completion": 0.0, "exit": row["exit"],
                            "log": row["log"], "attempts": row["attempts"]})  # fmt: skip
            continue
        sim = report["sim"]
        courses.append(
            {
                "seed": row["seed"],
                "result": sim["result"],
                "completion": sim["completion"],
                "collisions": sim["collisions"],
                "junctions_reached": sim["junctions_reached"],
                "junctions_passed": sim["junctions_passed"],
                "distance_m": sim["distance_m"],
                "mean_abs_heading_error_deg": sim["mean_abs_heading_error_deg"],
                "forged_commands": sim["forged_commands"],
                "max_stop_latency_ms": sim["max_stop_latency_ms"],
                "deadline_misses": report["deadline_misses"],
                "safe_stops": report["safe_stops"],
                "e2e_p99_ms": report["latency_ms"]["end_to_end"]["p99"],
                "wall_s": row["wall_s"],
                "attempts": row["attempts"],  # more than 1: a Ray worker died under it (sim/ray_courses.py)
            }
        )
    completions = [c["completion"] for c in courses]
    finished = sum(c["result"] == "finished" for c in courses)
    reached = sum(c.get("junctions_reached", 0) for c in courses)
    passed = sum(c.get("junctions_passed", 0) for c in courses)
    return {
        "profile": contender.profile.name,
        "label": contender.label,
        "model": contender.model,
        "style": style,
        "seeds": [c["seed"] for c in courses],
        "mean_completion": round(float(np.mean(completions)), 4),
        # A percentile bootstrap over the courses (sim/intervals.py)
        "mean_completion_95": [round(v, 4) for v in bootstrap_mean_interval(completions)],
        "finished": finished,
        "finish_rate": round(finished / len(courses), 4),
        "finish_rate_95": [round(v, 4) for v in wilson_interval(finished, len(courses))],  # Wilson's
        "collisions": sum(c.get("collisions", 0) for c in courses),
        "retries": sum(c["attempts"] - 1 for c in courses),
        # Of the junctions the robot came to, the share it left by the course's way: the measure of
        # "Depth Estimation in Sparse Path Networks"
        "path_selection": {
            "reached": reached,
            "passed": passed,
            "accuracy": round(passed / reached, 4) if reached else None,
        },
        "courses": courses,
    }


def format_table(summary: dict[str, Any]) -> str:
    """The table as Markdown, so a model card can carry it as printed. The junctions column is
    left out where no course came to a junction, as in a corridor, which has none."""
    choice = summary["path_selection"]
    junctions = bool(choice["reached"])
    selection = ""
    if junctions:
        selection = f", path selection {choice['accuracy']:.3f} ({choice['passed']} of {choice['reached']} junctions)"
    columns = ["seed", "result", "completion", *(["junctions passed"] if junctions else []), "distance m",
               "heading error deg", "collisions", "deadline misses"]  # fmt: skip
    completion_low, completion_high = summary["mean_completion_95"]
    finish_low, finish_high = summary["finish_rate_95"]
    lines = [
        f"{summary['profile']}, style {summary['style']}: mean completion {summary['mean_completion']:.3f} "
        f"(95 %: {completion_low:.3f} to {completion_high:.3f}), {summary['finished']}/{len(summary['courses'])} "
        f"finished (95 %: {finish_low:.3f} to {finish_high:.3f}), {summary['collisions']} collisions{selection}"
        + _retried(summary.get("retries", 0)),
        "",
        "| " + " | ".join(columns) + " |",
        "|---:|---|" + "---:|" * (len(columns) - 2),
    ]
    for c in summary["courses"]:
        if c["result"] == "no_report":
            cells = [str(c["seed"]), f"no report (exit {c['exit']}, see {c['log']})", "0", *[""] * (len(columns) - 3)]
        else:
            cells = [str(c["seed"]), c["result"], f"{c['completion']:.3f}"]
            if junctions:
                cells.append(f"{c['junctions_passed']}/{c['junctions_reached']}")
            cells += [f"{c['distance_m']:.1f}", f"{c['mean_abs_heading_error_deg']:.1f}", str(c["collisions"]),
                      str(c["deadline_misses"])]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _retried(retries: int) -> str:
    if not retries:
        return ""
    return f", {retries} {'course' if retries == 1 else 'courses'} driven again after a Ray worker died under it"


class Progress:
    """A bar through the courses on a terminal; a line per finished course otherwise (CI logs)."""

    def __init__(self, total: int, stream: TextIO) -> None:
        self.total = total
        self.count = 0
        self.stream = stream
        self.tty = stream.isatty()
        self.began = time.monotonic()
        self._lock = threading.Lock()  # courses finish on the pool's threads
        self._show("")

    def done(self, row: dict[str, Any]) -> dict[str, Any]:
        sim = (row["report"] or {}).get("sim", {})
        with self._lock:
            self.count += 1
            self._show(f"seed {row['seed']}: {sim.get('result', 'no report')} {sim.get('completion', 0):.2f}")
        return row

    def _show(self, last: str) -> None:
        elapsed = time.monotonic() - self.began
        filled = round(30 * self.count / max(1, self.total))
        line = f"courses [{'#' * filled}{'.' * (30 - filled)}] {self.count}/{self.total} {elapsed:5.0f} s  {last}"
        if self.tty:
            self.stream.write(f"\r{line}   ")
        elif last:
            self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
