"""`--record FILE.mcap` and `navrun replay`: a real drive recorded, opened with the mcap reader, and
replayed bit-identically; the recorder's queue never blocks a tick and counts what it drops."""

import json
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import onnx
import pytest
from mcap.reader import make_reader
from onnx import numpy_helper

from runtime.pipeline import load_pipeline
from runtime.recording import writer
from runtime.recording.schema import CHANNELS, META_MODEL, META_RUN
from runtime.recording.writer import Recorder

from .fakes import PROFILE, FakeCamera, FakeClock, FakeLink, FakeRunner, arm, fake_loop

NAVRUN = str(Path(sys.executable).with_name("navrun"))
TICKS = 300


def navrun(*args: str, timeout: float = 180) -> subprocess.CompletedProcess[str]:
    return subprocess.run([NAVRUN, *args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """300 ticks of spherical in its simulated world, recorded, with the run report."""
    folder = tmp_path_factory.mktemp("recorded")
    mcap, report = folder / "drive.mcap", folder / "r.json"
    args = ("--profile", "spherical", "--lockstep", "--sim-seed", "3", "--frames", str(TICKS), "--quiet")
    result = navrun(*args, "--record", str(mcap), "--report", str(report))
    assert result.returncode == 0, result.stderr
    return mcap, json.loads(report.read_text())


def test_a_recorded_drive_opens_with_the_mcap_reader_and_has_every_channel(recorded):
    mcap, report = recorded
    with mcap.open("rb") as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        counts = summary.statistics.channel_message_counts
        by_topic = {channel.topic: counts.get(cid, 0) for cid, channel in summary.channels.items()}
        schemas = {summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
        metadata = {record.name: dict(record.metadata) for record in reader.iter_metadata()}
        ticks = [json.loads(m.data) for _, _, m in reader.iter_messages(topics=[CHANNELS["tick"].topic])]
        frame = next(json.loads(m.data) for _, _, m in reader.iter_messages(topics=[CHANNELS["camera"].topic]))
    assert set(by_topic) == {channel.topic for channel in CHANNELS.values()}
    assert by_topic["/navrun/tick"] == TICKS and by_topic["/camera"] == report["record"]["written"]["frames"] > 0
    assert by_topic["/navrun/telemetry"] > 0 and by_topic["/navrun/log"] >= 1  # "armed, driving" at least
    assert {"foxglove.CompressedImage", "foxglove.Log"} <= schemas
    assert set(frame) == {"timestamp", "frame_id", "data", "format"} and frame["format"] == "png"
    assert metadata[META_RUN]["profile"] == "spherical"
    assert metadata[f"{META_MODEL}model"]["sha256"] == report["model"]["sha256"]
    assert json.loads(metadata[f"{META_MODEL}model"]["contract"])["arch"] == report["model"]["arch"]
    assert [t["tick"] for t in ticks] == list(range(TICKS))
    driven = [t for t in ticks if t["action"] == "DRIVE"]
    assert driven and all(t["command"] is not None and len(t["logits"]) == 7 for t in driven if t["frame_seq"])
    assert set(driven[-1]["stages_us"]) >= {"capture", "preprocess", "infer", "filter", "actuate"}
    assert report["record"]["dropped"] == {"ticks": 0, "log_messages": 0}


def test_a_replay_with_the_same_model_makes_every_command_bit_identical(recorded, tmp_path):
    mcap, _ = recorded
    out = tmp_path / "replay.json"
    result = navrun("replay", str(mcap), "--report", str(out))
    assert result.returncode == 0, result.stderr
    replayed = json.loads(out.read_text())
    assert replayed["ticks"] == TICKS and replayed["inferred"] > 0
    assert replayed["changed_commands"] == 0 and replayed["changed_classes"] == 0
    assert replayed["identical_logits"] == replayed["inferred"]
    assert "0 commands changed" in result.stdout


def test_a_goal_drive_replays_towards_the_world_s_goal_view_it_recorded(tmp_path):
    """Room 5's goal view is not the profile's: the replay must take the attached one."""
    mcap, out = tmp_path / "goal.mcap", tmp_path / "replay.json"
    recorded = navrun("--profile", "goal", "--sim-seed", "5", "--frames", "60", "--quiet", "--record", str(mcap))
    assert recorded.returncode == 0, recorded.stderr
    result = navrun("replay", str(mcap), "--report", str(out))
    assert result.returncode == 0, result.stderr
    replayed = json.loads(out.read_text())
    assert replayed["inferred"] > 0 and replayed["identical_logits"] == replayed["inferred"]
    assert replayed["changed_commands"] == 0


def test_a_replay_with_another_model_counts_the_changed_commands_and_their_confusion(recorded, tmp_path):
    """A copy of the bundled model whose output bias favours the last class (+90, hard left) by
    far: every frame decides that class, so every tick that steered by another changes."""
    mcap, _ = recorded
    model = onnx.load(str(Path(load_pipeline(PROFILE).first.path)))
    output_layer = next(node for node in model.graph.node if node.output[0] == "logits")
    bias = next(init for init in model.graph.initializer if init.name == output_layer.input[2])
    values = numpy_helper.to_array(bias).copy()
    values[-1] += 1e4
    bias.CopyFrom(numpy_helper.from_array(values, bias.name))
    changed = tmp_path / "left.onnx"
    onnx.save(model, str(changed))
    out = tmp_path / "replay.json"
    result = navrun("replay", str(mcap), "--model", str(changed), "--report", str(out))
    assert result.returncode == 0, result.stderr
    replayed = json.loads(out.read_text())
    confusion = np.array(replayed["confusion"]["rows_recorded_columns_replayed"])
    assert replayed["identical_logits"] == 0
    assert replayed["changed_classes"] == confusion.sum() - np.trace(confusion) > 0
    assert confusion[:, :-2].sum() == 0  # nothing but the favoured class (or none) after the change
    assert replayed["changed_commands"] > 0 and "recorded class (rows)" in result.stdout


def test_a_recording_drives_the_live_loop_as_its_camera(recorded, tmp_path):
    mcap, _ = recorded
    report = tmp_path / "r.json"
    result = navrun("--profile", "spherical", "--camera", f"replay:{mcap}", "--port", "sim://", "--quiet",
                    "--report", str(report))  # fmt: skip
    assert result.returncode == 0, result.stderr
    driven = json.loads(report.read_text())
    assert driven["camera"] == {
        "uri": f"replay:{mcap}",
        "ended": True,
        "error": None,
        "reopens": 0,
        "timestamps": "arrival",
    }
    assert driven["supervisor"]["stopped_because"] == "the camera source ended"
    assert driven["actions"]["DRIVE"] > 0
    depth = navrun("--profile", "scooter", "--camera", f"replay:{mcap}", "--port", "sim://", "--quiet")
    assert depth.returncode == 2
    assert f"replay:{mcap}: its frames are bgr8, and the profile's camera is depth16_mm" in depth.stderr


def test_bad_input_is_one_line_and_exit_2(tmp_path):
    missing = navrun("replay", str(tmp_path / "none.mcap"))
    assert missing.returncode == 2 and missing.stderr.strip().endswith("none.mcap: no such recording")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    unreadable = navrun("replay", str(junk))
    assert unreadable.returncode == 2 and "not a readable MCAP file" in unreadable.stderr
    assert len(unreadable.stderr.strip().splitlines()) == 1
    nowhere = navrun("--profile", "spherical", "--frames", "10", "--record", str(tmp_path / "no" / "x.mcap"))
    assert nowhere.returncode == 2 and "--record" in nowhere.stderr and "does not exist" in nowhere.stderr


def test_an_event_pipeline_s_voxel_grids_are_recorded_raw_and_replay_through_its_recurrent_state(tmp_path):
    mcap, out = tmp_path / "event.mcap", tmp_path / "replay.json"
    recorded = navrun("--profile", "event", "--frames", "40", "--quiet", "--record", str(mcap))
    assert recorded.returncode == 0, recorded.stderr
    with mcap.open("rb") as stream:
        frame = next(json.loads(m.data) for _, _, m in make_reader(stream).iter_messages(topics=["/camera/raw"]))
    assert frame["shape"] == [5, 96, 128] and frame["dtype"] == "float32"
    result = navrun("replay", str(mcap), "--report", str(out))
    assert result.returncode == 0, result.stderr
    replayed = json.loads(out.read_text())
    assert replayed["frame_codec"] == "raw" and replayed["inferred"] == 40
    assert replayed["identical_logits"] == 40 and replayed["changed_commands"] == 0


def test_a_full_queue_drops_and_counts_ticks_and_never_waits(tmp_path):
    """The writer stalls (a slow disk); the control thread's after_tick still returns at once, the
    ticks past the queue's capacity are dropped and counted, and the rest are written after."""
    clock = FakeClock()
    camera, runner, link = FakeCamera(clock), FakeRunner(clock), FakeLink()
    loop = fake_loop(clock, camera, runner, link)
    recorder = Recorder(tmp_path / "r.mcap", PROFILE, load_pipeline(PROFILE), "png", lambda: clock.now, queue_bytes=0)
    stalled, took = threading.Event(), threading.Event()
    write = recorder._write

    def slow_write(item):
        took.set()
        stalled.wait()
        write(item)

    recorder._write = slow_write
    recorder.start()
    arm(loop)
    recorder.after_tick(loop)
    assert took.wait(10)  # the writer holds the first tick, and waits
    capacity = recorder.report(loop)["record"]["queue_capacity"]
    for _ in range(capacity + 20):
        loop.tick()
        recorder.after_tick(loop)
    assert recorder.dropped["ticks"] == 20
    stalled.set()
    recorder.close()
    written = recorder.written["ticks"]
    assert written == capacity + 1
    with (tmp_path / "r.mcap").open("rb") as stream:
        ticks = [json.loads(m.data)["tick"] for _, _, m in make_reader(stream).iter_messages(topics=["/navrun/tick"])]
    assert len(ticks) == written and ticks == sorted(ticks)


def test_a_writer_stuck_on_a_hung_disk_does_not_hold_up_the_exit(tmp_path, monkeypatch):
    monkeypatch.setattr(writer, "CLOSE_TIMEOUT_S", 0.2)
    clock = FakeClock()
    loop = fake_loop(clock, FakeCamera(clock), FakeRunner(clock), FakeLink())
    recorder = Recorder(tmp_path / "r.mcap", PROFILE, load_pipeline(PROFILE), "png", lambda: clock.now)
    hung, took = threading.Event(), threading.Event()

    def hung_write(item):
        took.set()
        hung.wait()

    recorder._write = hung_write
    recorder.start()
    try:
        arm(loop)
        recorder.after_tick(loop)
        assert took.wait(10)
        recorder.close()  # returns: the writer is left behind
        assert recorder.report(loop)["record"]["error"] == "the writer did not finish within 0.2 s"
    finally:
        hung.set()
