"""`navrun eval`: drive many simulated courses with the real loop, and score them.

Each course is one `navrun --profile P --sim --lockstep` run in its own process, so what is scored
is exactly what a user runs: the real loop, the real serial protocol, the world's own referee.
"""

import argparse
import json
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from profiles import Profile, load_profile
from runtime.pipeline import load_pipeline
from runtime.processes import NAVRUN
from sim.course_map import draw_course_map
from sim.intervals import bootstrap_mean_interval, wilson_interval
from sim.scene import scene_for
from sim.seeds import parse_seeds
from sim.style import STYLE_CHOICES, Style, load_style

HELP = "drive simulated courses with the real loop; prints a table and the mean completion"
COURSE_TIMEOUT_S = 1800.0  # a course that takes longer than this has hung


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--profile",
        required=True,
        help="a bundled profile (spherical, scooter, maze, event, goal) or a profile .toml with a [world]",
    )
    parser.add_argument("--seeds", default="0..19", help="course seeds, e.g. 0..19 (default), never trained on")
    parser.add_argument("--style", default="default", help=STYLE_CHOICES)
    parser.add_argument("--jobs", type=int, default=1, help="courses driven at once (default 1)")
    parser.add_argument("--model", help="ONNX model, instead of the profile's; of a pipeline, NAME=FILE replaces one")
    parser.add_argument("--sim-length", type=float, help="course length in metres (default: the world's own)")
    parser.add_argument("--out", type=Path, help="folder for summary.json, reports and maps (default eval-P-STYLE)")


def run(args: argparse.Namespace) -> int:
    profile = load_profile(args.profile)
    style = load_style(args.style)  # a bad style is one line now, not one per course
    seeds = parse_seeds(args.seeds)
    if args.jobs < 1:
        raise ValueError(f"--jobs must be at least 1, got {args.jobs}")
    if args.model:  # checked once here, else every course would fail on its own
        load_pipeline(profile, args.model)
    out = args.out or Path(f"eval-{profile.name}-{Path(args.style).stem}")
    out.mkdir(parents=True, exist_ok=True)
    progress = Progress(len(seeds), sys.stderr)
    with ThreadPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(lambda seed: progress.done(_drive(args, seed, out)), seeds))
    progress.close()
    for row in rows:
        if row["report"] is not None:
            _draw(profile, style, args.sim_length, row, out)
    summary = _summary(profile.name, args.style, rows)
    (out / "summary.json").write_text(json.dumps(summary, indent=2), encoding="utf-8")
    print(format_table(summary))
    print(f"wrote {out / 'summary.json'} and a map per course in {out}/")
    return 0 if all(row["report"] is not None for row in rows) else 1


def _drive(args: argparse.Namespace, seed: int, out: Path) -> dict[str, Any]:
    report_path, log_path = out / f"seed{seed}.json", out / f"seed{seed}.log"
    report_path.unlink(missing_ok=True)
    command = [
        sys.executable, "-m", NAVRUN, "--profile", args.profile, "--sim", "--lockstep", "--quiet",
        "--sim-seed", str(seed), "--sim-style", args.style, "--report", str(report_path),
        *(["--model", args.model] if args.model else []),
        *(["--sim-length", str(args.sim_length)] if args.sim_length else []),
    ]  # fmt: skip
    began = time.monotonic()
    with log_path.open("w", encoding="utf-8") as log:
        try:
            code = subprocess.run(command, stdout=log, stderr=log, stdin=subprocess.DEVNULL,
                                  timeout=COURSE_TIMEOUT_S, check=False).returncode  # fmt: skip
        except subprocess.TimeoutExpired:
            code = None
    report = json.loads(report_path.read_text(encoding="utf-8")) if report_path.exists() else None
    return {"seed": seed, "exit": code, "wall_s": round(time.monotonic() - began, 1), "report": report,
            "log": str(log_path)}  # fmt: skip


def _draw(profile: Profile, style: Style, length_m: float | None, row: dict[str, Any], out: Path) -> None:
    sim = row["report"]["sim"]
    scene = scene_for(profile, row["seed"], style, length_m)
    title = f"{profile.name} seed {row['seed']} {sim['style']}: {sim['result']}, completion {sim['completion']:.2f}"
    draw_course_map(scene, sim["path"], profile.steering.classes_deg, sim["failure_at"], title,
                    out / f"seed{row['seed']}.png")  # fmt: skip


def _summary(profile: str, style: str, rows: list[dict[str, Any]]) -> dict[str, Any]:
    courses = []
    for row in rows:
        report = row["report"]
        if report is None or "result" not in report.get("sim", {}):
            courses.append({"seed": row["seed"], "result": "no_report", "completion": 0.0, "exit": row["exit"],
                            "log": row["log"]})  # fmt: skip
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
            }
        )
    completions = [c["completion"] for c in courses]
    finished = sum(c["result"] == "finished" for c in courses)
    reached = sum(c.get("junctions_reached", 0) for c in courses)
    passed = sum(c.get("junctions_passed", 0) for c in courses)
    return {
        "profile": profile,
        "style": style,
        "seeds": [c["seed"] for c in courses],
        "mean_completion": round(float(np.mean(completions)), 4),
        # A percentile bootstrap over the courses (sim/intervals.py)
        "mean_completion_95": [round(v, 4) for v in bootstrap_mean_interval(completions)],
        "finished": finished,
        "finish_rate": round(finished / len(courses), 4),
        "finish_rate_95": [round(v, 4) for v in wilson_interval(finished, len(courses))],  # Wilson's
        "collisions": sum(c.get("collisions", 0) for c in courses),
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
        f"finished (95 %: {finish_low:.3f} to {finish_high:.3f}), {summary['collisions']} collisions{selection}",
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
