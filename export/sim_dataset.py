"""`navrun dataset sim`: a training set from the simulated world's courses (export/sim_recording.py
records them), with the paper's own step after: rotation synthesis (spherical), class balancing
(scooter), or none (maze), and the provenance the trained model's contract names.
"""

import dataclasses
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tqdm import tqdm

from export.contracts import steering_table
from export.data import Sample, balance_small_angles, synthesize_rotations, write_dataset
from export.models import config_for
from export.sim_recording import Policy, Wander, record_courses
from profiles import Profile
from sim.style import Style

PROVENANCE = "dataset.json"


def make_sim_dataset(
    profile: Profile,
    style: Style,
    seeds: list[int],
    out: Path,
    *,
    every: int | None = None,
    max_offset: int | None = None,
    per_frame: int = 1,
    seed: int = 0,
    length_m: float | None = None,
    driver: Sequence[Path] = (),
    jobs: int = 1,
    ray_address: str | None = None,
) -> tuple[list[Sample], int]:
    """Record the courses under out/recorded, `jobs` at a time (or on Ray, at ray_address; "" for
    the cluster this machine belongs to), then the paper's own step: rotation
    synthesis (spherical), class balancing (scooter), or none (maze). Writes out/labels.csv and
    out/dataset.json; returns the final samples and how many frames were recorded."""
    kind = profile.world.kind
    if kind == "room":
        raise ValueError(
            f"profile {profile.name}'s rooms have no course to record: "
            f"navrun train-sim --profile {profile.name} samples its view pairs (docs/models.md)"
        )
    every = every or max(1, round(profile.rate_hz / 10))
    wander = Wander(max_offset=max_offset or {"corridor": 4, "trail": 2, "maze": 1}[kind])
    if jobs < 1:
        raise ValueError(f"jobs must be at least 1, got {jobs}")
    policy = Policy(driver, profile) if driver else None  # a driver that will not load fails here, before any course
    raw = out / "recorded"
    samples: list[Sample] = []
    bar = tqdm(seeds, desc="courses", unit="course", file=sys.stderr, disable=None)
    recordings = record_courses(profile, style, seeds, raw, every, wander, seed, length_m, policy, jobs, ray_address)
    for count, recording in enumerate(recordings, start=1):
        samples += recording.samples
        bar.update()
        last = f"{recording.result.value} {recording.completion:.2f}"
        if recording.attempts > 1:
            last += f" (recorded again: a Ray worker died under {recording.attempts - 1} attempts)"
        bar.set_postfix(frames=len(samples), last=last)
        if bar.disable:  # no terminal (a log, CI): a line per course, as navrun eval prints
            print(f"courses {count}/{len(seeds)}: seed {recording.seed} {last}, {len(samples)} frames", file=sys.stderr)
    bar.close()
    write_dataset(raw, samples)
    if kind == "corridor":
        table = steering_table(config_for("scooter", len(profile.steering.classes_deg)))
        final = balance_small_angles(samples, table, 1.0, seed)
    elif kind == "trail":
        k = (len(profile.steering.classes_deg) - 1) // 2
        final = synthesize_rotations(samples, out, k, per_frame, 1.0, seed)
    else:  # a maze view does not rotate into another, and "Navigation in Simulation" balanced nothing
        final = samples
    write_dataset(out, final)
    label = f"{policy.name}, labelled by the expert" if policy else "expert with perturbations"
    write_provenance(out, profile, style, seeds, every, wander, label)
    return final, len(samples)


def write_provenance(
    out: Path, profile: Profile, style: Style, seeds: list[int], every: int, wander: Wander, driver: str
) -> None:
    """dataset.json: what made the frames, so the trained model's contract can name its course seeds."""
    (out / PROVENANCE).write_text(
        json.dumps(
            {
                "source": "navrun dataset sim",
                "profile": profile.name,
                "style": style.name,
                "course_seeds": seeds,
                "every": every,
                "driver": driver,
                "wander": dataclasses.asdict(wander),
            },
            indent=2,
        ),
        encoding="utf-8",
    )


def read_provenance(folder: Path) -> dict[str, Any]:
    """A dataset folder's dataset.json, as write_provenance wrote it."""
    return json.loads((folder / PROVENANCE).read_text(encoding="utf-8"))
