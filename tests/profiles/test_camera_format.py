"""The one camera-format table: every format a profile may name is in it, and each says what it is."""

import typing

import numpy as np
import pytest

from profiles.camera_format import FORMATS, camera_format
from profiles.schema import Camera


def test_the_table_has_exactly_the_formats_a_profile_may_name():
    allowed = typing.get_args(typing.get_type_hints(Camera)["format"])
    assert set(FORMATS) == set(allowed)


@pytest.mark.parametrize(
    ("name", "shape", "dtype", "unit"),
    [
        ("bgr8", (48, 64, 3), np.uint8, None),
        ("depth16_mm", (48, 64), np.uint16, "mm"),
        ("depth32f_m", (48, 64), np.float32, "m"),
        ("events", (5, 48, 64), np.float32, None),
    ],
)
def test_each_format_gives_its_frames_shape_dtype_and_depth_unit(name, shape, dtype, unit):
    fmt = Camera(format=name, width=64, height=48, event_bins=5).frame_format
    assert fmt.frame_shape(64, 48, 5) == shape
    assert np.dtype(fmt.dtype) == dtype
    assert fmt.depth_unit == unit
    assert fmt.events == (name == "events")


def test_an_unknown_format_is_refused_in_one_line_naming_the_known_ones():
    with pytest.raises(ValueError, match="choose one of bgr8, depth16_mm, depth32f_m, events"):
        camera_format("rgb24")
