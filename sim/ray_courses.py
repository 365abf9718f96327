"""Evaluation courses as Ray tasks, on a cluster (`navrun eval --ray [ADDRESS]`).

A course is the same `navrun --sim --lockstep` run as on this machine (sim/course_run.py), so it
scores the same wherever it runs: lockstep courses repeat exactly. Nothing comes through a shared
disk: the code travels as Ray's `py_modules` (sim/ray_tasks.py), and the files a course reads (a
profile file and the models and images it names, a --model file, a style file and its textures)
travel by value with each task, to be written into the task's own temporary folder. The
course's report, log and map come back as values. A course whose worker died every time it was
sent is a row with no report, and its log says so.
"""

import json
import os
import shutil
import socket
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path, PurePosixPath
from typing import Any

import firmware_bridge
import profiles
import runtime
import sim
from profiles import load_profile, profile_path
from runtime.infer import model_path
from runtime.pipeline import split_model_argument, stage_files
from sim.course_run import Course, drive_course
from sim.ray_tasks import ray_map, write_files
from sim.style import style_files

PACKAGES = (runtime, sim, profiles, firmware_bridge)  # what `navrun --sim` imports, and no more
Files = dict[str, bytes]  # a relative POSIX path in the task's folder, and the file's bytes


def drive_on_ray(
    courses: Sequence[tuple[Course, Path]], address: str, done: Callable[[dict[str, Any]], dict[str, Any]]
) -> list[dict[str, Any]]:
    """Every course's row, in the order given, each also passed to done() as it comes in. Each
    report, log and map is written where a local run writes it: out/seedN.json, .log and .png."""
    # A contender's files are read once, and shared by its courses, which differ only by seed.
    shipping = {template: _shipped(template) for template in {replace(course, seed=0) for course, _ in courses}}
    shipped = [_with_seed(shipping[replace(course, seed=0)], course.seed) for course, _ in courses]
    rows: list[dict[str, Any] | None] = [None] * len(courses)
    for outcome in ray_map(_drive_in_task, shipped, address, PACKAGES):
        course, out = courses[outcome.index]
        if outcome.lost:
            row = _lost(course, out, outcome.attempts, outcome.lost)
        else:
            row = _landed(outcome.value, out, outcome.attempts)
        rows[outcome.index] = done(row)
    driven = [row for row in rows if row is not None]
    if len(driven) != len(courses):  # ray_map yields every task, lost or not: this is a defect
        raise RuntimeError(f"Ray gave {len(driven)} of {len(courses)} courses")
    return driven


def _with_seed(shipped: tuple[Course, Files], seed: int) -> tuple[Course, Files]:
    course, files = shipped
    return replace(course, seed=seed), files


def _drive_in_task(course: Course, files: Files) -> dict[str, Any]:
    """On a worker: the course's files written into a folder of its own, the course driven there
    by this worker's copy of the packages, and what it left returned by value."""
    folder = Path(tempfile.mkdtemp(prefix=f"navrun-seed{course.seed}-"))
    try:
        write_files(folder, files)
        local = _relocated(course, folder)
        # The course's own processes import the packages Ray shipped, not whatever is installed here.
        shipped_roots = {str(Path(package.__file__).resolve().parent.parent) for package in PACKAGES}
        environment = dict(os.environ)
        environment["PYTHONPATH"] = os.pathsep.join([*sorted(shipped_roots), environment.get("PYTHONPATH", "")])
        row = drive_course(local, folder, environment)
        log = Path(row["log"])
        row["log_text"] = log.read_text(encoding="utf-8", errors="replace")
        course_map = folder / f"seed{course.seed}.png"  # the world's, beside the report
        row["map_png"] = course_map.read_bytes() if course_map.exists() else None
        row["node"] = socket.gethostname()
        return row
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _landed(row: dict[str, Any], out: Path, attempts: int) -> dict[str, Any]:
    log_path, report_path = out / f"seed{row['seed']}.log", out / f"seed{row['seed']}.json"
    map_path = report_path.with_suffix(".png")
    log_path.write_text(row.pop("log_text"), encoding="utf-8")
    for path in (report_path, map_path):
        path.unlink(missing_ok=True)
    course_map = row.pop("map_png")
    if course_map is not None:
        map_path.write_bytes(course_map)
    if row["report"] is not None:  # its paths are the task's folder's, gone with it
        row["report"].get("sim", {})["map"] = str(map_path) if course_map is not None else None
        report_path.write_text(json.dumps(row["report"], indent=2), encoding="utf-8")
    return {**row, "log": str(log_path), "attempts": attempts}


def _lost(course: Course, out: Path, attempts: int, why: str) -> dict[str, Any]:
    log_path = out / f"seed{course.seed}.log"
    log_path.write_text(f"lost on Ray: the worker died under each of {attempts} attempts; the last: {why}\n",
                        encoding="utf-8")  # fmt: skip
    return {"seed": course.seed, "exit": None, "wall_s": 0.0, "report": None, "log": str(log_path),
            "attempts": attempts}  # fmt: skip


# Where a task's folder keeps each kind of file the course names
PROFILE_DIR, MODEL_DIR, STYLE_DIR = "profile", "model", "style"


def _shipped(course: Course) -> tuple[Course, Files]:
    """The course as a worker will run it (its file arguments relative to the task's folder) and
    the files, read here."""
    files: Files = {}
    profile_arg = course.profile
    if Path(course.profile).suffix == ".toml":
        path = profile_path(course.profile)
        profile_arg = f"{PROFILE_DIR}/{path.name}"
        files[profile_arg] = path.read_bytes()
        for needed in _profile_files(course.profile):
            files[f"{PROFILE_DIR}/{_inside(needed, path.parent, course.profile)}"] = needed.read_bytes()
    model_arg = course.model
    if course.model:
        name, file = split_model_argument(course.model)
        shipped_model = f"{MODEL_DIR}/{Path(file).name}"
        files[shipped_model] = Path(file).read_bytes()
        model_arg = shipped_model if name is None else f"{name}={shipped_model}"
    style_arg = course.style
    needed_style = style_files(course.style)
    if needed_style:
        style_path = needed_style[0]
        style_arg = f"{STYLE_DIR}/{style_path.name}"
        for needed in needed_style:
            files[f"{STYLE_DIR}/{_inside(needed, style_path.parent, course.style)}"] = needed.read_bytes()
    return replace(course, profile=profile_arg, model=model_arg, style=style_arg), files


def _profile_files(profile_arg: str) -> list[Path]:
    """The files a profile names: its model or its pipeline's, and a goal image."""
    profile = load_profile(profile_arg)
    named = [path for _, path in stage_files(profile)] if profile.model.stages else [model_path(profile)]
    if profile.model.goal_image:
        named.append(Path(profile.source).parent / profile.model.goal_image)
    return named


def _inside(path: Path, folder: Path, owner: str) -> str:
    """path as a relative POSIX path under folder, which the task's folder can hold as it is."""
    try:
        relative = path.resolve().relative_to(folder.resolve())
    except ValueError:
        raise ValueError(f"--ray: {owner} names {path}, outside its own folder {folder}; a task carries only "
                         "the files beside it or below it") from None  # fmt: skip
    return str(PurePosixPath(*relative.parts))


def _relocated(course: Course, folder: Path) -> Course:
    """The shipped course's relative file arguments, made absolute in the task's folder."""

    def inside(argument: str) -> str:
        shipped = any(argument.startswith(f"{kind}/") for kind in (PROFILE_DIR, MODEL_DIR, STYLE_DIR))
        return str(folder / argument) if shipped else argument

    model = None
    if course.model is not None:
        name, file = split_model_argument(course.model)
        model = inside(file) if name is None else f"{name}={inside(file)}"
    return replace(course, profile=inside(course.profile), model=model, style=inside(course.style))
