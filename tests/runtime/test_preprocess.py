from dataclasses import replace

import cv2
import numpy as np
import pytest

from runtime.contract import DepthPreprocess, ImagePreprocess
from runtime.preprocess import DepthPreprocessor, ImagePreprocessor, blanked_pixels, disc_mask

SPEC = ImagePreprocess("image", 101, 101, "area", "yuv", 25, (0.4, 0.5, 0.45), (0.2, 0.1, 0.05))


def reference(frame: np.ndarray, spec: ImagePreprocess) -> np.ndarray:
    """The contract's steps written out plainly, to check the optimised version against."""
    resized = cv2.resize(frame, (spec.width, spec.height), interpolation=cv2.INTER_AREA)
    yuv = cv2.cvtColor(resized, cv2.COLOR_BGR2YUV).astype(np.float64) / 255.0
    normalised = (yuv - np.array(spec.mean)) / np.array(spec.std)
    normalised[disc_mask(spec.width, spec.height, spec.mask_radius_px)] = 0.0
    return normalised.transpose(2, 0, 1)[None].astype(np.float32)


def test_image_matches_the_contract_steps():
    frame = np.random.default_rng(0).integers(0, 256, (480, 640, 3), dtype=np.uint8)
    np.testing.assert_allclose(ImagePreprocessor(SPEC)(frame), reference(frame, SPEC), atol=1e-5)


def test_grey_with_a_centre_crop_keeps_the_middle_of_the_frame_at_its_aspect():
    spec = ImagePreprocess("image", 112, 112, "area", "gray", 0, (0.5,), (0.25,), "centre")
    frame = np.random.default_rng(1).integers(0, 256, (224, 298, 3), dtype=np.uint8)
    middle = frame[:, 37:261]  # 224 of the 298 columns, centred
    expected = cv2.cvtColor(cv2.resize(middle, (112, 112), interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2GRAY)
    out = ImagePreprocessor(spec)(frame)
    assert out.shape == (1, 1, 112, 112)
    np.testing.assert_allclose(out[0, 0], (expected / 255.0 - 0.5) / 0.25, atol=1e-5)


def test_the_sky_disc_is_zero_and_its_radius_is_exact():
    out = ImagePreprocessor(SPEC)(np.full((300, 300, 3), 200, np.uint8))[0]
    assert (out[:, 50, 50] == 0).all() and (out[:, 50, 25] == 0).all()  # on the radius
    assert (out[:, 50, 24] != 0).all()  # just outside


def test_buffers_are_reused():
    pre = ImagePreprocessor(SPEC)
    frame = np.zeros((120, 160, 3), np.uint8)
    assert pre(frame) is pre(frame)


def test_wrong_frames_are_refused():
    with pytest.raises(ValueError, match="HxWx3 uint8"):
        ImagePreprocessor(SPEC)(np.zeros((10, 10), np.uint8))


DEPTH = DepthPreprocess("depth", 64, 48, "nearest", 15.0)


def test_depth_in_mm_and_in_m_agree():
    mm = np.random.default_rng(1).integers(0, 20000, (480, 640)).astype(np.uint16)
    from_mm = DepthPreprocessor(DEPTH, "mm")(mm).copy()
    from_m = DepthPreprocessor(DEPTH, "m")(mm.astype(np.float32) / 1000)
    np.testing.assert_allclose(from_mm, from_m, atol=1e-6)
    assert from_mm.shape == (1, 1, 48, 64)


def test_depth_is_clipped_at_15m_scaled_to_unit_range_and_holes_stay_zero():
    depth = np.zeros((48, 64), np.float32)
    depth[0, 0], depth[0, 1], depth[0, 2], depth[0, 3] = 7.5, 30.0, np.nan, np.inf
    out = DepthPreprocessor(DEPTH, "m")(depth)[0, 0]
    assert out[0, 0] == pytest.approx(0.5) and out[0, 1] == 1.0
    assert out[0, 2] == 0.0 and out[0, 3] == 0.0 and out[1, 1] == 0.0


def test_depth_unit_must_match_the_frame():
    with pytest.raises(ValueError, match="uint16"):
        DepthPreprocessor(DEPTH, "mm")(np.zeros((48, 64), np.float32))
    with pytest.raises(ValueError, match="'mm' or 'm'"):
        DepthPreprocessor(DEPTH, "cm")


FRAME = ImagePreprocess("image", 101, 101, "area", "yuv", 25, (0.1, 0.2, 0.3), (2.0, 1.0, 0.5), standardise="frame")


def test_frame_standardising_gives_each_channel_zero_mean_and_unit_spread_before_the_contracts():
    frame = np.random.default_rng(2).integers(0, 256, (202, 202, 3), dtype=np.uint8)
    out = ImagePreprocessor(FRAME)(frame)[0].astype(np.float64)
    outside = ~disc_mask(101, 101, 25)
    standardised = out[:, outside] * np.array(FRAME.std)[:, None] + np.array(FRAME.mean)[:, None]
    np.testing.assert_allclose(standardised.mean(axis=1), 0.0, atol=1e-5)
    np.testing.assert_allclose(standardised.std(axis=1), 1.0, atol=1e-5)
    assert (out[:, ~outside] == 0).all()


def test_frame_standardising_undoes_a_change_of_light_and_contrast_across_the_frame():
    coarse = np.random.default_rng(3).integers(50, 200, (6, 6, 3), dtype=np.uint8)
    frame = cv2.resize(coarse, (202, 202), interpolation=cv2.INTER_LINEAR)  # a scene, not pixel noise
    dimmer = (frame * 0.6 + 30).round().astype(np.uint8)  # no channel clips
    unit = replace(FRAME, mean=(0.0, 0.0, 0.0), std=(1.0, 1.0, 1.0))  # the gap in frame std units
    for spec, differ in ((unit, False), (SPEC, True)):
        pre = ImagePreprocessor(spec)
        gap = np.abs(pre(frame).copy() - pre(dimmer)).max()
        assert (gap > 1.0) if differ else (gap < 0.15), (spec.standardise, gap)


def test_a_flat_frame_standardises_to_zero_rather_than_to_noise():
    out = ImagePreprocessor(FRAME)(np.full((202, 202, 3), 90, np.uint8))[0]
    outside = ~disc_mask(101, 101, 25)
    standardised = out[:, outside] * np.array(FRAME.std)[:, None] + np.array(FRAME.mean)[:, None]
    assert np.abs(standardised).max() < 1e-5


CONTRAST = replace(FRAME, mask_radius_px=36, standardise="contrast")


def contrast_reference(frame: np.ndarray, spec: ImagePreprocess) -> np.ndarray:
    """The contrast channels written out plainly: over the ground outside the mask, luma less its
    mean, the chroma's distance from its mean, and the luma's distance; each standardised."""
    resized = cv2.resize(frame, (spec.width, spec.height), interpolation=cv2.INTER_AREA)
    y, u, v = cv2.cvtColor(resized, cv2.COLOR_BGR2YUV).astype(np.float64).transpose(2, 0, 1)
    ground = ~disc_mask(spec.width, spec.height, spec.mask_radius_px)
    luma = y - y[ground].mean()
    channels = (luma, np.hypot(u - u[ground].mean(), v - v[ground].mean()), np.abs(luma))
    out = np.zeros((3, spec.height, spec.width))
    for i, channel in enumerate(channels):
        standardised = (channel - channel[ground].mean()) / max(channel[ground].std(), 1.0)
        out[i][ground] = ((standardised - spec.mean[i]) / spec.std[i])[ground]
    return out[None]


def test_contrast_standardising_computes_what_its_definition_says():
    frame = np.random.default_rng(4).integers(0, 256, (202, 202, 3), dtype=np.uint8)
    np.testing.assert_allclose(ImagePreprocessor(CONTRAST)(frame), contrast_reference(frame, CONTRAST), atol=1e-4)


def _ground_with_trail(grass_yuv: tuple[int, int, int], trail_offset: tuple[int, int, int]) -> np.ndarray:
    """A BGR frame of mottled grass of one YUV colour with a trail across it, offset from the grass."""
    mottle = cv2.resize(np.random.default_rng(5).normal(0, 12, (12, 12)), (202, 202), interpolation=cv2.INTER_LINEAR)
    yuv = np.empty((202, 202, 3))
    yuv[:] = grass_yuv
    yuv[:, 90:112] += trail_offset
    yuv[..., 0] += mottle  # light and shade, in luma alone
    return cv2.cvtColor(yuv.round().clip(0, 255).astype(np.uint8), cv2.COLOR_YUV2BGR)


def test_contrast_standardising_does_not_see_which_way_the_ground_s_colour_points():
    # Green grass with a trail more red than it, against dry grass with a trail as far from it in
    # another direction of chroma: the same scene, in colours the frame standardising still tells apart.
    green = _ground_with_trail((120, 110, 140), (8, 20, 15))
    dry = _ground_with_trail((130, 140, 110), (8, -15, 20))
    unit = {standardise: replace(CONTRAST, standardise=standardise, mean=(0.0,) * 3, std=(1.0,) * 3)
            for standardise in ("frame", "contrast")}  # fmt: skip
    gaps = {}
    for standardise, spec in unit.items():
        pre = ImagePreprocessor(spec)
        gaps[standardise] = float(np.abs(pre(green).copy() - pre(dry)).max())
    assert gaps["contrast"] < 0.15 and gaps["frame"] > 1.0, gaps


def test_a_flat_frame_has_no_contrast():
    out = ImagePreprocessor(replace(CONTRAST, mean=(0.0,) * 3, std=(1.0,) * 3))(np.full((202, 202, 3), 90, np.uint8))
    assert np.abs(out).max() < 1e-5


@pytest.mark.parametrize("standardise", ["contrast", "chroma_axes"])
def test_chroma_standardising_needs_yuv(standardise):
    with pytest.raises(ValueError, match=f"standardise '{standardise}' needs color 'yuv', got 'bgr'"):
        ImagePreprocessor(replace(CONTRAST, color="bgr", standardise=standardise))


def _lens_frame(corners: tuple[int, int, int]) -> np.ndarray:
    """A 202x202 fisheye frame: a coloured scene inside the lens circle, the corners filled with corners."""
    coarse = np.random.default_rng(6).integers(40, 220, (8, 8, 3), dtype=np.uint8)
    frame = cv2.resize(coarse, (202, 202), interpolation=cv2.INTER_LINEAR)
    frame[~disc_mask(202, 202, 101)] = corners
    return frame


@pytest.mark.parametrize("standardise", ["dataset", "frame", "contrast"])
def test_what_lies_beyond_the_lens_circle_does_not_reach_the_network(standardise):
    # Black corners, as the camera gives, against bright ones: with a lens circle the network's
    # input is the same, so a frame's statistics are its image's, and the corners are 0.
    spec = replace(CONTRAST, standardise=standardise, lens_radius_px=50)
    pre = ImagePreprocessor(spec)
    black = pre(_lens_frame((0, 0, 0))).copy()
    bright = pre(_lens_frame((250, 30, 200)))
    np.testing.assert_array_equal(black, bright)
    assert (black[0][:, ~disc_mask(101, 101, 50)] == 0).all()
    assert (black[0][:, ~blanked_pixels(spec)] != 0).mean() > 0.99
    without = ImagePreprocessor(replace(spec, lens_radius_px=0))
    assert np.abs(without(_lens_frame((0, 0, 0))).copy() - without(_lens_frame((250, 30, 200)))).max() > 0.5


def test_blanked_pixels_are_the_mask_disc_and_beyond_the_lens_circle():
    spec = replace(SPEC, mask_radius_px=36, lens_radius_px=50)
    ys, xs = np.mgrid[:101, :101]
    radius = np.hypot(xs - 50, ys - 50)
    np.testing.assert_array_equal(blanked_pixels(spec), (radius <= 36) | (radius > 50))
    assert not blanked_pixels(replace(spec, mask_radius_px=0, lens_radius_px=0)).any()


AXES = replace(CONTRAST, standardise="chroma_axes", lens_radius_px=50)


def chroma_axes_reference(frame: np.ndarray, spec: ImagePreprocess) -> np.ndarray:
    """The chroma_axes channels written out plainly, with numpy's eigenvectors."""
    resized = cv2.resize(frame, (spec.width, spec.height), interpolation=cv2.INTER_AREA)
    y, u, v = cv2.cvtColor(resized, cv2.COLOR_BGR2YUV).astype(np.float64).transpose(2, 0, 1)
    kept = ~blanked_pixels(spec)
    chroma = np.stack([u - u[kept].mean(), v - v[kept].mean()])
    _, vectors = np.linalg.eigh(np.cov(chroma[:, kept], bias=True))
    axes = [vectors[:, 1] @ chroma.reshape(2, -1), vectors[:, 0] @ chroma.reshape(2, -1)]
    channels = [y - y[kept].mean()] + [
        a.reshape(y.shape) * np.sign((a.reshape(y.shape)[kept] ** 3).sum()) for a in axes
    ]
    out = np.zeros((3, spec.height, spec.width))
    for i, channel in enumerate(channels):
        out[i][kept] = (channel[kept] / max(channel[kept].std(), 1.0) - spec.mean[i]) / spec.std[i]
    return out[None]


def test_chroma_axes_computes_what_its_definition_says():
    coarse = np.random.default_rng(7).integers(0, 256, (12, 12, 3), dtype=np.uint8)
    frame = cv2.resize(coarse, (202, 202), interpolation=cv2.INTER_LINEAR)
    np.testing.assert_allclose(ImagePreprocessor(AXES)(frame), chroma_axes_reference(frame, AXES), atol=1e-4)


def test_chroma_axes_does_not_see_which_way_the_ground_s_colour_points():
    green = _ground_with_trail((120, 110, 140), (8, 20, 15))
    dry = _ground_with_trail((130, 140, 110), (8, -15, 20))  # the trail's chroma offset turned by 90 degrees
    pre = ImagePreprocessor(replace(AXES, mean=(0.0,) * 3, std=(1.0,) * 3))
    assert np.abs(pre(green).copy() - pre(dry)).max() < 0.15


def test_chroma_axes_keeps_which_side_of_the_ground_a_colour_lies_on():
    # A trail on one side of the grass's chroma, and a patch as far on the other: contrast's
    # distance puts both high, chroma_axes puts the trail high on its first axis and the patch low.
    yuv = np.empty((202, 202, 3))
    yuv[:] = (120, 110, 140)
    yuv[:, 90:112] += (0, 20, 15)
    yuv[30:40, 20:30] -= (0, 20, 15)
    frame = cv2.cvtColor(yuv.astype(np.uint8), cv2.COLOR_YUV2BGR)
    trail, patch = (slice(None), slice(46, 55)), (slice(15, 20), slice(10, 15))  # at the 101x101 input
    unit = dict(mean=(0.0,) * 3, std=(1.0,) * 3, mask_radius_px=0, lens_radius_px=0)
    axes = ImagePreprocessor(replace(AXES, **unit))(frame)[0][1]
    assert axes[trail].min() > 0.5 and axes[patch].max() < -0.5
    contrast = ImagePreprocessor(replace(CONTRAST, **unit))(frame)[0][1]
    assert contrast[trail].min() > 1.0 and contrast[patch].min() > 1.0
