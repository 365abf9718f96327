"""`navrun dataset from-recording`: a recording's driven frames, each labelled with the class nearest
the command sent; the frames that were not driven left out by why; one-line refusals."""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.records import Chunk, Metadata
from mcap.stream_reader import StreamReader

from export.recording_dataset import read_voxel_grid

NAVRUN = str(Path(sys.executable).with_name("navrun"))


def record(path: Path, profile: str, frames: int) -> Path:
    """The bundled model driving synthetic frames into the simulated controller, recorded."""
    command = [NAVRUN, "--profile", profile, "--camera", "synthetic://", "--port", "sim://", "--quiet"]
    result = subprocess.run(
        [*command, "--frames", str(frames), "--record", str(path)], capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 0, result.stderr
    return path


@pytest.fixture(scope="module")
def scooter_drive(tmp_path_factory) -> Path:
    return record(tmp_path_factory.mktemp("drives") / "scooter.mcap", "scooter", 120)


def metadata_end(mcap: Path) -> int:
    """Where the file's last metadata record ends: before the first chunk of messages."""
    end = 0
    with mcap.open("rb") as stream:
        for record in StreamReader(stream, emit_chunks=True).records:
            if isinstance(record, Chunk):
                return end
            if isinstance(record, Metadata):
                end = stream.tell()
    return end


def dataset(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([NAVRUN, "dataset", "from-recording", *args], capture_output=True, text=True, timeout=120)


def test_a_drive_becomes_frames_labels_and_its_provenance(scooter_drive, tmp_path):
    out = tmp_path / "data"
    result = dataset(str(scooter_drive), "--out", str(out))
    assert result.returncode == 0, result.stderr
    rows = (out / "labels.csv").read_text().splitlines()
    assert rows[0] == "frame,label,sequence,previous"
    info = json.loads((out / "dataset.json").read_text())
    assert info["profile"] == "scooter" and info["camera_format"] == "depth16_mm"
    assert info["samples"] == len(rows) - 1 > 50
    # The ticks before the controller armed, and those while the robot was still, are left out.
    assert info["left_out"]["not armed"] > 0
    assert info["frames_seen"] == info["samples"] + sum(info["left_out"].values())
    [source] = info["recordings"]
    assert len(source["sha256"]) == 64 and source["cut"] is None
    assert f"{info['samples']} frames of {info['frames_seen']}" in result.stdout


def test_recordings_of_two_profiles_are_refused_in_one_line(scooter_drive, tmp_path):
    spherical = record(tmp_path / "spherical.mcap", "spherical", 20)
    result = dataset(str(scooter_drive), str(spherical), "--out", str(tmp_path / "data"))
    assert result.returncode == 2
    assert result.stderr.strip() == (
        f"navrun dataset: {spherical}: a recording of profile 'spherical', and {scooter_drive} is of 'scooter'"
    )


def test_a_recording_cut_short_gives_what_it_has_and_says_so(scooter_drive, tmp_path):
    cut = tmp_path / "cut.mcap"
    data = scooter_drive.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    result = dataset(str(cut), "--out", str(tmp_path / "data"))
    assert result.returncode == 0, result.stderr
    assert f"note: {cut} was cut short: read " in result.stderr
    info = json.loads((tmp_path / "data" / "dataset.json").read_text())
    assert info["recordings"][0]["cut"].startswith(f"{cut} was cut short") and info["samples"] > 0


def test_a_recording_without_frames_or_not_a_recording_is_refused(scooter_drive, tmp_path):
    header_only = tmp_path / "empty.mcap"
    header_only.write_bytes(scooter_drive.read_bytes()[: metadata_end(scooter_drive)])  # no chunk of ticks
    result = dataset(str(header_only), "--out", str(tmp_path / "a"))
    assert result.returncode == 2
    assert result.stderr.strip().splitlines()[-1] == (
        f"navrun dataset: {header_only}: no frames in it (was it recorded with --record?)"
    )
    text = tmp_path / "notes.mcap"
    text.write_text("not a recording")
    result = dataset(str(text), "--out", str(tmp_path / "b"))
    assert result.returncode == 2 and "not a readable MCAP file" in result.stderr


def test_subsampling_and_balancing_apply_after_the_selection(scooter_drive, tmp_path):
    shutil.rmtree(tmp_path / "data", ignore_errors=True)
    result = dataset(str(scooter_drive), "--out", str(tmp_path / "data"), "--fps-out", "4")
    assert result.returncode == 0, result.stderr
    info = json.loads((tmp_path / "data" / "dataset.json").read_text())
    assert info["steps"]["subsample"] == {"fps_in": 16.0, "fps_out": 4.0, "kept": info["samples"]}
    assert info["samples"] <= 4 * (120 / 16) + 4


def test_the_sharpness_filter_and_balancing_apply_and_are_recorded(scooter_drive, tmp_path):
    result = dataset(str(scooter_drive), "--out", str(tmp_path / "data"), "--sharpness", "--balance")
    assert result.returncode == 0, result.stderr
    steps = json.loads((tmp_path / "data" / "dataset.json").read_text())["steps"]
    assert steps["sharpness"]["group"] == 16 and steps["balance"]["kept"] <= steps["sharpness"]["kept"]


def test_drives_towards_a_goal_keep_their_goal_view_and_train_the_goal_network(tmp_path):
    drives = [record(tmp_path / f"goal-{n}.mcap", "goal", 50) for n in (1, 2)]
    result = dataset(*map(str, drives), "--out", str(tmp_path / "data"))
    assert result.returncode == 0, result.stderr
    info = json.loads((tmp_path / "data" / "dataset.json").read_text())
    assert info["goals"] == {"goal-1": "goals/goal-1.png", "goal-2": "goals/goal-2.png"}
    # Turns on the spot move the robot without speed: they are driven frames, not holds.
    assert "held" not in info["left_out"] and info["samples"] > 50
    model = tmp_path / "model"
    trained = subprocess.run(
        [NAVRUN, "train", "--data", str(tmp_path / "data"), "--arch", "goal", "--epochs", "1", "--out", str(model)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert trained.returncode == 0, trained.stderr
    driven = subprocess.run(
        [NAVRUN, "--profile", "goal", "--model", str(model / "model.onnx"), "--camera", "synthetic://",
         "--port", "sim://", "--frames", "20", "--quiet"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert driven.returncode == 0, driven.stderr


def test_a_goal_network_is_not_trained_on_frames_without_their_goal(scooter_drive, tmp_path):
    dataset(str(scooter_drive), "--out", str(tmp_path / "data"))
    result = subprocess.run(
        [NAVRUN, "train", "--data", str(tmp_path / "data"), "--arch", "goal", "--profile", "goal", "--out",
         str(tmp_path / "model")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert result.returncode == 2
    assert "no goal view for the frames of scooter: were they driven towards one?" in result.stderr


def test_drives_of_an_event_camera_teach_the_path_stage_that_then_drives(tmp_path):
    drives = [record(tmp_path / f"route-{n}.mcap", "event", 80) for n in (1, 2)]
    thinned = dataset(*map(str, drives), "--out", str(tmp_path / "thinned"), "--fps-out", "5", "--balance")
    assert thinned.returncode == 2 and not (tmp_path / "thinned").exists()
    assert thinned.stderr.strip() == (
        "navrun dataset: --fps-out, --balance: an event camera's drives are kept whole, in tick order, "
        "for the path stage's memory"
    )
    result = dataset(*map(str, drives), "--out", str(tmp_path / "data"))
    assert result.returncode == 0, result.stderr
    frames = sorted((tmp_path / "data" / "frames").iterdir())
    assert frames and all(frame.suffix == ".npz" for frame in frames)
    assert read_voxel_grid(frames[0]).shape == (5, 96, 128)  # the voxel grid as capture binned it
    model = tmp_path / "model"
    trained = subprocess.run(
        [NAVRUN, "train", "--data", str(tmp_path / "data"), "--arch", "event-path", "--epochs", "1", "--out",
         str(model)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert trained.returncode == 0, trained.stderr
    assert f"drive it with --model path={model / 'path.onnx'}" in trained.stdout
    # The recorded depth stage, unchanged since, with the new path stage after it.
    replayed = subprocess.run([NAVRUN, "replay", str(drives[0]), "--model", f"path={model / 'path.onnx'}"],
                              capture_output=True, text=True, timeout=120)  # fmt: skip
    assert replayed.returncode == 0, replayed.stderr
    assert replayed.stdout.startswith(f"replayed 80 ticks (80 frames) of {drives[0]}")
    report = tmp_path / "report.json"
    driven = subprocess.run(
        [NAVRUN, "--profile", "event", "--model", f"path={model / 'path.onnx'}", "--camera", "synthetic://",
         "--port", "sim://", "--frames", "20", "--quiet", "--report", str(report)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert driven.returncode == 0, driven.stderr
    depth, path = json.loads(report.read_text())["pipeline"]
    assert depth["name"] == "depth" and depth["path"].endswith("profiles/event-depth.onnx")
    assert path["name"] == "path" and path["path"] == str(model / "path.onnx") and path["trained"]
