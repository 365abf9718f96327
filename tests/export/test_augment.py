from dataclasses import replace

import numpy as np
import pytest
import torch

from export.augment import CHROMA_ZERO, Augmentation, BatchAugmenter
from runtime.contract import DepthPreprocess, ImagePreprocess
from runtime.preprocess import disc_mask

MEAN = (0.4, 0.5, 0.5)
STD = (0.2, 0.05, 0.05)
SIZE = 15
SPEC = ImagePreprocess("image", SIZE, SIZE, "area", "yuv", mask_radius_px=2, mean=MEAN, std=STD)
MASK = torch.from_numpy(disc_mask(SIZE, SIZE, 2))


def normalised(yuv: torch.Tensor) -> torch.Tensor:
    out = (yuv - torch.tensor(MEAN).reshape(1, 3, 1, 1)) / torch.tensor(STD).reshape(1, 3, 1, 1)
    out[:, :, MASK] = 0.0
    return out


def to_yuv(x: torch.Tensor) -> torch.Tensor:
    return x * torch.tensor(STD).reshape(1, 3, 1, 1) + torch.tensor(MEAN).reshape(1, 3, 1, 1)


def batch(n: int = 64) -> torch.Tensor:
    """Frames with a saturated left half, a grey right half, and a black corner (outside a fisheye)."""
    yuv = torch.empty(n, 3, SIZE, SIZE)
    yuv[:, 0] = 0.5
    yuv[:, 1:] = CHROMA_ZERO
    yuv[:, 1, :, :6] = CHROMA_ZERO - 0.1
    yuv[:, 2, :, :6] = CHROMA_ZERO + 0.05
    yuv[:, 0, 0, 0] = 0.0
    yuv[:, 1:, 0, 0] = CHROMA_ZERO
    return normalised(yuv)


def test_nothing_asked_changes_nothing():
    x, y = batch(), torch.randint(0, 7, (64,))
    out_x, out_y = BatchAugmenter(Augmentation(), SPEC, 7)(x, y, torch.Generator().manual_seed(0))
    assert torch.equal(out_x, x) and torch.equal(out_y, y)


def test_a_mirrored_frame_carries_the_mirrored_class():
    x, y = batch(), torch.randint(0, 7, (64,))
    out_x, out_y = BatchAugmenter(Augmentation(mirror=True), SPEC, 7)(x, y, torch.Generator().manual_seed(0))
    flipped = torch.tensor([torch.equal(a, b.flip(-1)) for a, b in zip(out_x, x, strict=True)])
    kept = torch.tensor([torch.equal(a, b) for a, b in zip(out_x, x, strict=True)])
    assert (flipped | kept).all() and flipped.any() and kept.any()
    assert torch.equal(out_y[flipped], 6 - y[flipped]) and torch.equal(out_y[kept], y[kept])


def test_colour_jitter_moves_hue_and_light_but_keeps_black_grey_and_the_mask():
    x, y = batch(), torch.zeros(64, dtype=torch.long)
    out_x, out_y = BatchAugmenter(Augmentation(colour_jitter=1.0), SPEC, 7)(x, y, torch.Generator().manual_seed(0))
    assert torch.equal(out_y, y)
    assert (out_x[:, :, MASK] == 0).all()
    yuv = to_yuv(out_x)
    assert ((yuv >= -1e-5) & (yuv <= 1 + 1e-5)).all()
    assert torch.allclose(yuv[:, :, 0, 0], to_yuv(x)[:, :, 0, 0], atol=1e-5)  # black stays black
    grey = yuv[:, 1:, 12, 13]
    assert torch.allclose(grey, torch.full_like(grey, CHROMA_ZERO), atol=1e-5)  # grey has no hue to turn
    hue = torch.atan2(yuv[:, 2, 12, 1] - CHROMA_ZERO, yuv[:, 1, 12, 1] - CHROMA_ZERO)
    assert np.ptp(np.degrees(hue.numpy())) > 180  # hues spread round the circle
    assert np.ptp(yuv[:, 0, 12, 13].numpy()) > 0.2  # and the light varies


def test_colour_jitter_of_a_share_leaves_the_other_frames_as_they_were():
    x, y = batch(256), torch.zeros(256, dtype=torch.long)
    out_x, _ = BatchAugmenter(Augmentation(colour_jitter=0.25), SPEC, 7)(x, y, torch.Generator().manual_seed(0))
    kept = torch.tensor([torch.equal(a, b) for a, b in zip(out_x, x, strict=True)])
    assert 0.6 < kept.float().mean() < 0.9  # 0.75 expected: 0.6 and 0.9 are 5 standard deviations out
    assert not torch.allclose(out_x[~kept], x[~kept])


@pytest.mark.parametrize("share", [-0.1, 1.5])
@pytest.mark.parametrize("field", ["colour_jitter", "hide_command"])
def test_a_share_outside_0_to_1_is_refused(field, share):
    with pytest.raises(ValueError, match="from 0 to 1"):
        Augmentation(**{field: share})


@pytest.mark.parametrize("standardise", ["frame", "contrast", "chroma_axes"])
def test_colour_jitter_on_frames_standardised_one_by_one_is_refused(standardise):
    with pytest.raises(ValueError, match=f"undone by standardise '{standardise}'"):
        BatchAugmenter(Augmentation(colour_jitter=0.5), replace(SPEC, standardise=standardise), 7)


def test_a_hidden_command_is_all_zeros_and_the_rest_are_kept():
    previous = torch.nn.functional.one_hot(torch.randint(0, 3, (400,)), 3).float()
    out = BatchAugmenter(Augmentation(hide_command=0.5), SPEC, 3).hide_commands(
        previous, torch.Generator().manual_seed(0)
    )
    hidden = (out == 0).all(1)
    assert torch.equal(out[~hidden], previous[~hidden])
    assert 0.4 < hidden.float().mean() < 0.6  # 0.5 expected: 0.4 and 0.6 are 4 standard deviations out


def test_no_hidden_command_asked_keeps_every_command():
    previous = torch.nn.functional.one_hot(torch.randint(0, 3, (64,)), 3).float()
    out = BatchAugmenter(Augmentation(), SPEC, 3).hide_commands(previous, torch.Generator().manual_seed(0))
    assert torch.equal(out, previous)


def test_colour_jitter_refuses_an_input_without_colour():
    depth = DepthPreprocess("depth", 64, 48, "nearest", 20.0)
    with pytest.raises(ValueError, match="YUV"):
        BatchAugmenter(Augmentation(colour_jitter=1.0), depth, 11)
