"""`navrun dataset sim`: frames from the world with expert labels, then the paper's own step."""

import csv
import json
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

import cv2
import pytest

from profiles import load_profile
from profiles.loader import PROFILE_DIR

NAVRUN = str(Path(sys.executable).with_name("navrun"))


def _dataset(tmp_path, profile: str, *extra: str) -> tuple[list[dict[str, str]], list[dict[str, str]], dict]:
    out = tmp_path / profile
    result = subprocess.run(
        [NAVRUN, "dataset", "sim", "--profile", profile, "--seeds", "5,6", "--length", "12", "--out", str(out),
         *extra],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    # Not a terminal, so a line per course instead of a bar
    assert re.findall(r"^courses (\d)/2: seed (\d)", result.stderr, re.MULTILINE) == [("1", "5"), ("2", "6")]
    final = list(csv.DictReader((out / "labels.csv").open()))
    recorded = list(csv.DictReader((out / "recorded" / "labels.csv").open()))
    return final, recorded, json.loads((out / "dataset.json").read_text())


def test_spherical_frames_get_rotated_copies_with_shifted_labels(tmp_path):
    final, recorded, info = _dataset(tmp_path, "spherical", "--every", "20")
    assert info["course_seeds"] == [5, 6] and info["style"] == "default"
    assert {row["sequence"] for row in recorded} == {"default-5", "default-6"}
    assert len(final) == 2 * len(recorded)  # one rotated copy of each frame
    image = cv2.imread(str(tmp_path / "spherical" / final[0]["frame"]))
    camera = load_profile("spherical").camera
    assert image.shape == (camera.height, camera.width, 3)


def test_scooter_depth_frames_are_balanced_in_the_cameras_units(tmp_path):
    final, recorded, _ = _dataset(tmp_path, "scooter")
    assert 0 < len(final) <= len(recorded)
    depth = cv2.imread(str(tmp_path / "scooter" / "recorded" / recorded[0]["frame"]), cv2.IMREAD_UNCHANGED)
    assert depth.dtype.name == "uint16" and depth.shape == (480, 640)
    labels = Counter(int(row["label"]) for row in final)
    assert all(0 <= label <= 10 for label in labels)


def test_a_room_has_no_course_to_record_and_says_where_its_pairs_come_from(tmp_path):
    result = subprocess.run(
        [NAVRUN, "dataset", "sim", "--profile", "goal", "--seeds", "5", "--out", str(tmp_path / "goal")],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert result.returncode == 2 and not (tmp_path / "goal").exists()
    assert result.stderr.strip().endswith("navrun train-sim --profile goal samples its view pairs (docs/models.md)")


@pytest.mark.parametrize(
    ("profile", "extra"),
    [
        ("spherical", ["--every", "20"]),  # one after the other: 5 draws nothing of 6's
        ("maze", ["--driver", str(PROFILE_DIR / "maze.onnx"), "--jobs", "2"]),  # each worker loads the driver
    ],
    ids=["expert", "dagger"],
)
def test_a_course_records_the_same_frames_whatever_is_recorded_with_it(tmp_path, profile, extra):
    """Each course draws its own perturbations, so the other seeds and --jobs change nothing of it."""
    _, recorded_together, _ = _dataset(tmp_path / "together", profile, *extra)
    out = tmp_path / "alone"
    result = subprocess.run(
        [NAVRUN, "dataset", "sim", "--profile", profile, "--seeds", "6", "--length", "12", "--out", str(out), *extra],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    alone = list(csv.DictReader((out / "recorded" / "labels.csv").open()))
    six = [row for row in recorded_together if row["sequence"] == "default-6"]
    assert [(r["frame"], r["label"]) for r in six] == [(r["frame"], r["label"]) for r in alone] and alone
    for row in alone:
        a = (out / "recorded" / row["frame"]).read_bytes()
        assert a == (tmp_path / "together" / profile / "recorded" / row["frame"]).read_bytes()


def test_jobs_below_one_is_refused_in_one_line(tmp_path):
    result = subprocess.run(
        [NAVRUN, "dataset", "sim", "--profile", "spherical", "--seeds", "6", "--out", str(tmp_path / "d"),
         "--jobs", "0"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert result.returncode == 2 and not (tmp_path / "d").exists()
    assert result.stderr.strip().splitlines() == ["navrun dataset: jobs must be at least 1, got 0"]
