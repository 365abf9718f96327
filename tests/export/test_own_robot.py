"""The own-robot loop of docs/own-robot.md, as a user runs it, on a profile of the user's own (the
scooter's, copied, with another camera and other classes) that has no model yet: drives by hand
through the page while recording (the world's expert at the page, through the teleop input path),
a dataset from the drives, training, a replay with the new model, and the new model driving."""

import json
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import onnxruntime

from profiles import profile_path
from runtime.contract import CONTRACT_KEY

NAVRUN = str(Path(sys.executable).with_name("navrun"))


def navrun(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    result = subprocess.run([NAVRUN, *args], capture_output=True, text=True, timeout=timeout)
    assert result.returncode == 0, f"navrun {' '.join(args)}: {result.stderr}"
    return result


def own_profile(folder: Path) -> Path:
    """The scooter's profile, copied: a 320x240 depth camera and 7 handlebar angles, -3..3."""
    text = profile_path("scooter").read_text()
    text = re.sub(r'(?m)^name = "scooter"', 'name = "myrobot"', text)
    text = re.sub(r"(?m)^width = 640", "width = 320", text, count=1)
    text = re.sub(r"(?m)^height = 480", "height = 240", text, count=1)
    text = re.sub(r"(?m)^classes_deg = \[.*\]", "classes_deg = [-3, -2, -1, 0, 1, 2, 3]", text)
    text = re.sub(r'(?m)^path = "scooter.onnx"', 'path = "myrobot.onnx"', text)
    path = folder / "myrobot.toml"
    path.write_text(text)
    return path


def test_drive_by_hand_record_train_replay_and_drive_on_a_profile_of_ones_own(tmp_path):
    profile = str(own_profile(tmp_path))

    def teleop(seed: int) -> dict:
        report = tmp_path / f"drive-{seed}.json"
        navrun("teleop", "--profile", profile, "--sim", "--sim-seed", str(seed), "--web", "0", "--sim-operator",
               "--record", str(tmp_path / f"drive-{seed}.mcap"), "--duration", "12", "--quiet",
               "--report", str(report))  # fmt: skip
        return json.loads(report.read_text())

    with ThreadPoolExecutor(2) as pool:
        drives = list(pool.map(teleop, (100, 101)))
    for report in drives:
        assert report["profile"] == "myrobot" and report["model"] is None  # no model yet
        assert report["supervisor"]["transitions"][0][0] == "ARMED" and report["malformed_frames"] == 0
        assert report["sim"]["distance_m"] > 5 and report["sim"]["collisions"] == 0

    recordings = [str(tmp_path / f"drive-{seed}.mcap") for seed in (100, 101)]
    navrun("dataset", "from-recording", *recordings, "--out", str(tmp_path / "data"))
    info = json.loads((tmp_path / "data" / "dataset.json").read_text())
    assert info["profile"] == "myrobot" and info["samples"] > 200
    assert set(info["classes"]) <= {str(c) for c in range(7)}

    navrun("train", "--data", str(tmp_path / "data"), "--arch", "scooter", "--classes", "7", "--epochs", "1",
           "--batch-size", "64", "--out", str(tmp_path / "model"))  # fmt: skip
    model = tmp_path / "model" / "model.onnx"
    replayed = navrun("replay", recordings[0], "--model", str(model), "--report", str(tmp_path / "replay.json"))
    assert "commands" in replayed.stdout + replayed.stderr
    report = tmp_path / "drive.json"
    navrun("--profile", profile, "--model", str(model), "--sim", "--sim-seed", "0", "--frames", "80", "--quiet",
           "--report", str(report))  # fmt: skip
    driven = json.loads(report.read_text())
    assert driven["model"]["trained"] is True and driven["frames"] == 80
    # The trained model's contract carries the drives it learnt from.
    metadata = onnxruntime.InferenceSession(str(model)).get_modelmeta().custom_metadata_map
    folders = json.loads(metadata[CONTRACT_KEY])["provenance"]["data"]["folders"]
    assert [r["sha256"] for r in folders[0]["recordings"]] == [r["sha256"] for r in info["recordings"]]
