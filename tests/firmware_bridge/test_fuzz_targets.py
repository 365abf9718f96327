"""The fuzz targets of `navrun fuzz`, driven here by hypothesis, and the inputs the long runs found."""

from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_bridge.fuzz import check_decoder, check_profile, damaged_stream

KEPT = Path(__file__).parent / "fuzz_regressions"
REGRESSIONS = sorted(p for p in KEPT.iterdir() if p.is_file())  # the C targets keep theirs in folders


@settings(max_examples=2000, deadline=None)
@given(st.binary(max_size=200))
def test_the_decoder_target_never_raises_nor_forges_on_any_choices(data):
    check_decoder(data)


@pytest.mark.parametrize("path", REGRESSIONS, ids=lambda p: p.name)
def test_inputs_kept_from_fuzzing_pass(path):
    check_decoder(path.read_bytes())


def test_a_replayed_frame_is_delivered_again_and_is_not_called_forged():
    sent, wire, _ = damaged_stream(
        (Path(__file__).parent / "fuzz_regressions" / "decoder-replayed-frame-is-not-forged").read_bytes()
    )
    assert len(sent) == 2 and wire.count(b"\x00") > len(sent)  # a frame arrives twice
    check_decoder((Path(__file__).parent / "fuzz_regressions" / "decoder-replayed-frame-is-not-forged").read_bytes())


@settings(max_examples=100, deadline=None)
@given(st.binary(max_size=300))
def test_the_profile_target_accepts_any_bytes(data):
    check_profile(data)
