"""A recording cut short by a kill or a power cut: what was written before the cut's chunk reads
back, replays bit-identically, and is said to be cut, in one line."""

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.records import Channel, Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk

from runtime.commands.replay import replay
from runtime.pipeline import pipeline_of
from runtime.recording.reader import Recording, RecordingError
from runtime.recording.schema import CHANNELS

NAVRUN = str(Path(sys.executable).with_name("navrun"))
TICKS = 300


def chunk_ends(mcap: Path) -> list[tuple[int, int]]:
    """For each chunk of a whole file, in order: the offset its record ends at, and its ticks."""
    found, topics = [], {}
    with mcap.open("rb") as stream:
        for record in StreamReader(stream, emit_chunks=True).records:
            if not isinstance(record, Chunk):
                continue
            ticks = 0
            for inner in breakup_chunk(record):
                if isinstance(inner, Channel):
                    topics[inner.id] = inner.topic
                elif isinstance(inner, Message) and topics.get(inner.channel_id) == CHANNELS["tick"].topic:
                    ticks += 1
            found.append((stream.tell(), ticks))
    return found


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    mcap = tmp_path_factory.mktemp("cut") / "drive.mcap"
    command = [NAVRUN, "--profile", "spherical", "--lockstep", "--sim-seed", "4", "--frames", str(TICKS), "--quiet"]
    result = subprocess.run([*command, "--record", str(mcap)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return mcap


def _replayed(recording: Recording) -> dict:
    return replay(recording, pipeline_of([(m.name, m.path) for m in recording.models], recording.profile))


def test_a_finished_file_cut_anywhere_reads_every_whole_chunk_before_the_cut(finished, tmp_path):
    ends = chunk_ends(finished)
    assert len(ends) >= 4, ends  # enough chunks for cuts to fall between and inside them
    whole = list(Recording(finished).ticks())
    assert len(whole) == TICKS
    size = finished.stat().st_size
    rng = random.Random(7)
    data = finished.read_bytes()
    # Offsets at random, and the edges: right after the metadata, on and just off chunk ends.
    offsets = sorted({*(rng.randrange(200, size - 1) for _ in range(12)), ends[0][0], ends[1][0] - 1, ends[1][0] + 1})
    for offset in offsets:
        cut = tmp_path / "cut.mcap"
        cut.write_bytes(data[:offset])
        recording = Recording(cut)
        expected = sum(ticks for end, ticks in ends if end <= offset)
        assert recording.cut is not None and recording.cut.ticks == expected, (offset, recording.cut)
        assert recording.profile.name == "spherical" and recording.models  # the metadata comes first
        ticks = list(recording.ticks())
        assert len(ticks) == expected
        for read, original in zip(ticks, whole, strict=False):
            assert read.fields == original.fields
            assert (read.pixels is None) == (original.pixels is None)
            assert read.pixels is None or (read.pixels == original.pixels).all()
        if expected:
            replayed = _replayed(recording)
            assert replayed["ticks"] == expected and replayed["changed_commands"] == 0
            assert replayed["identical_logits"] == replayed["inferred"] > 0


def test_a_cut_inside_the_header_is_not_a_recording(finished, tmp_path):
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(finished.read_bytes()[:5])
    with pytest.raises(RecordingError, match="not a readable MCAP file"):
        Recording(cut)


def test_a_recorder_killed_mid_run_leaves_a_file_that_replays_and_says_it_was_cut(tmp_path):
    mcap = tmp_path / "killed.mcap"
    proc = subprocess.Popen(
        [NAVRUN, "--profile", "spherical", "--lockstep", "--frames", "100000", "--quiet", "--record", str(mcap)],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # the world goes with it, as a power cut takes everything
    )
    try:
        deadline = time.monotonic() + 120
        # Well past the first sync: some chunks are on disk, and the writer is busy with more.
        while not mcap.exists() or mcap.stat().st_size < 4_000_000:
            assert time.monotonic() < deadline and proc.poll() is None, "the recording does not grow"
            time.sleep(0.1)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    report = tmp_path / "replay.json"
    result = subprocess.run(
        [NAVRUN, "replay", str(mcap), "--report", str(report)], capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stderr
    said = [line for line in result.stderr.splitlines() if "was cut short" in line]
    assert len(said) == 1 and f"{mcap} was cut short: read " in said[0], result.stderr
    replayed = json.loads(report.read_text())
    assert replayed["ticks"] > 0 and replayed["changed_commands"] == 0
    assert replayed["identical_logits"] == replayed["inferred"] > 0


def test_the_replay_camera_drives_a_cut_recording_to_its_cut(finished, tmp_path):
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(finished.read_bytes()[: finished.stat().st_size // 2])
    report = tmp_path / "r.json"
    command = [NAVRUN, "--profile", "spherical", "--camera", f"replay:{cut}", "--port", "sim://", "--quiet"]
    result = subprocess.run(
        [*command, "--report", str(report)],
        capture_output=True,
        text=True,
        timeout=300,
        stdin=subprocess.DEVNULL,
    )
    assert result.returncode == 0, result.stderr
    assert sum("was cut short" in line for line in result.stderr.splitlines()) == 1, result.stderr
    camera = json.loads(report.read_text())["camera"]
    assert camera["ended"] and camera["error"] is None
