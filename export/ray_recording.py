"""Dataset courses as Ray tasks (`navrun dataset sim --ray`, `navrun train-sim --ray`).

Each task records one course on a worker, into a temporary folder of its own, with the same
`CoursePlan` as a local run (the profile and the style go by value, textures and all), and
returns its frames by value; the driver model's files go with each task. The frames are written
here where a local run writes them, so the dataset is the same, file for file. A course lost on
every attempt stops the dataset: a training set with a course silently missing is not the
recipe's.
"""

import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import export
import firmware_bridge
import profiles
import runtime
import sim
from export.sim_recording import CoursePlan, CourseRecording, Policy
from sim.ray_tasks import in_order, ray_map, write_files

# What recording imports: export.sim_recording needs no torch (a contract in pyproject.toml).
PACKAGES = (runtime, sim, profiles, firmware_bridge, export)
Files = dict[str, bytes]  # a path relative to the recording's folder, and the file's bytes


def record_on_ray(plan: CoursePlan, seeds: list[int], policy: Policy | None, address: str) -> Iterator[CourseRecording]:
    """The courses in the order of seeds, each as soon as those before it are in."""
    models = [path.read_bytes() for path in policy.models] if policy else []
    arguments = [(plan, course_seed, models) for course_seed in seeds]
    for outcome in in_order(ray_map(_record_in_task, arguments, address, PACKAGES), len(seeds)):
        if outcome.lost:
            raise RuntimeError(f"course seed {seeds[outcome.index]}: its Ray worker died under each of "
                               f"{outcome.attempts} attempts; the last: {outcome.lost}")  # fmt: skip
        recording, files = outcome.value
        write_files(plan.out, files)
        samples = [replace(sample, frame=plan.out / sample.frame) for sample in recording.samples]
        yield replace(recording, samples=samples, attempts=outcome.attempts)


def _record_in_task(plan: CoursePlan, course_seed: int, models: list[bytes]) -> tuple[CourseRecording, Files]:
    """On a worker: the course recorded in a folder of its own; its frames and samples returned
    relative to it."""
    folder = Path(tempfile.mkdtemp(prefix=f"navrun-record-{course_seed}-"))
    try:
        paths = []
        for index, data in enumerate(models):
            path = folder / "driver" / f"model-{index}.onnx"
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
            paths.append(path)
        policy = Policy(paths, plan.profile) if paths else None
        root = folder / "recorded"
        recording = replace(plan, out=root).record(course_seed, policy)
        files = {str(path.relative_to(root)): path.read_bytes() for path in root.rglob("*") if path.is_file()}
        samples = [replace(sample, frame=sample.frame.relative_to(root)) for sample in recording.samples]
        return replace(recording, samples=samples), files
    finally:
        shutil.rmtree(folder, ignore_errors=True)
