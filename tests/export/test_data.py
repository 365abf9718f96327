import cv2
import numpy as np
import pytest

from export.contracts import default_preprocess
from export.data import (
    DatasetError,
    Sample,
    balance_small_angles,
    channel_stats,
    heading_rotation_deg,
    offset_weights,
    read_dataset,
    reject_blurry,
    relative_sharpness,
    rotate_about_centre,
    split_by_sequence,
    subsample,
    synthesize_rotations,
    write_dataset,
)
from export.models import config_for

from .synthetic import fisheye_frame, write_fisheye_dataset


def test_sharp_frames_score_higher_than_blurred_ones():
    rng = np.random.default_rng(0)
    sharp = fisheye_frame(rng)
    blurred = cv2.GaussianBlur(sharp, (0, 0), 3)
    scores = relative_sharpness([sharp, blurred, sharp, blurred])
    assert scores.sum() == pytest.approx(1.0, abs=1e-3)  # relative over the M frames
    assert scores[0] > 0.25 > scores[1] and scores[2] > scores[3]


def test_blurry_frames_are_rejected_and_sharp_ones_kept(tmp_path):
    rng = np.random.default_rng(1)
    samples = []
    for i in range(10):
        frame = fisheye_frame(rng)
        if i in (3, 7):
            frame = cv2.GaussianBlur(frame, (0, 0), 4)
        path = tmp_path / f"{i}.png"
        cv2.imwrite(str(path), frame)
        samples.append(Sample(path, 3, "a"))
    kept, scores = reject_blurry(samples, group=10, threshold=0.9)
    assert [s.frame.name for s in samples if s not in kept] == ["3.png", "7.png"]
    assert min(scores[3], scores[7]) < 0.9 <= min(s for i, s in enumerate(scores) if i not in (3, 7))


def test_subsample_keeps_n_random_frames_per_second(tmp_path):
    samples = [Sample(tmp_path / f"{i}.png", 0, seq) for seq in ("a", "b") for i in range(180)]
    kept = subsample(samples, fps_in=60, fps_out=2, seed=0)
    assert len(kept) == 2 * 3 * 2  # 2 sequences x 3 seconds x 2 frames
    assert len(set(kept)) == len(kept)


def test_rotation_by_90_is_exact_about_the_centre():
    image = np.random.default_rng(2).integers(0, 255, (101, 101, 3), dtype=np.uint8)
    np.testing.assert_array_equal(rotate_about_centre(image, 90), np.rot90(image))
    np.testing.assert_array_equal(rotate_about_centre(image, -90), np.rot90(image, -1))


def test_rotation_keeps_the_centre_and_moves_a_point_where_expected():
    image = np.zeros((101, 101), np.uint8)
    image[90, 50] = 255  # straight ahead: below the centre
    image[50, 50] = 128
    turned = rotate_about_centre(image, heading_rotation_deg(3, 30.0))  # class +3: a 90 degree left turn
    assert turned[50, 50] == 128
    y, x = np.unravel_index(np.argmax(turned == 255), turned.shape)
    # A best heading 90 degrees to the left sits to the left of the centre in the upward image.
    assert (y, x) == (50, 10)


def test_synthesised_frames_carry_label_plus_offset(tmp_path):
    base = write_fisheye_dataset(tmp_path / "base", sequences=1, frames=3, k=3)
    made = synthesize_rotations(base, tmp_path / "syn", k=3, per_frame=6, spread=1.0, seed=0)
    assert len(made) == 3 * 7
    assert sorted({s.label for s in made}) == list(range(7))
    for sample in made:
        if sample in base:
            continue
        offset = int(sample.frame.stem.split("_")[1])
        assert sample.label == 3 + offset
        original = cv2.imread(str(base[int(sample.frame.stem.split("_")[0])].frame))
        np.testing.assert_array_equal(
            cv2.imread(str(sample.frame)), rotate_about_centre(original, heading_rotation_deg(offset, 30.0))
        )


def test_small_offsets_are_drawn_more_often():
    weights = offset_weights(3, spread=1.0)
    assert 0 not in weights
    assert weights[1] == weights[-1] > weights[2] > weights[3]


def test_balance_discards_only_excess_small_angle_frames(tmp_path):
    table = [float(d) for d in range(-5, 6)]  # class 5 is 0 degrees
    labels = [5] * 50 + [4] * 30 + [6] * 25 + [0] * 8 + [10] * 12
    samples = [Sample(tmp_path / f"{i}.png", label, "a") for i, label in enumerate(labels)]
    kept = balance_small_angles(samples, table, small_deg=1.0, seed=0)
    counts = {label: sum(s.label == label for s in kept) for label in set(labels)}
    assert counts == {5: 12, 4: 12, 6: 12, 0: 8, 10: 12}


def test_channel_stats_of_a_flat_image():
    spec = default_preprocess(config_for("model2"))
    image = np.full((200, 200, 3), (10, 200, 90), np.uint8)
    mean, std = channel_stats([image, image], spec)
    expected = cv2.cvtColor(image[:1, :1], cv2.COLOR_BGR2YUV)[0, 0] / 255.0
    assert mean == pytest.approx(tuple(expected), abs=1e-6)
    assert max(std) < 1e-3


def _sides(samples: list[Sample], seed: int = 3) -> tuple[set[str], set[str]]:
    train, val = split_by_sequence(samples, 0.25, seed)
    return {s.sequence for s in train}, {s.sequence for s in val}


def test_split_never_cuts_a_sequence(tmp_path):
    samples = [Sample(tmp_path / f"{s}{i}", 0, s) for s in "abcdefgh" for i in range(5)]
    train, val = _sides(samples)
    assert train.isdisjoint(val) and train | val == set("abcdefgh")


def test_more_sequences_leave_every_earlier_one_on_its_side(tmp_path):
    def recordings(names: range) -> list[Sample]:
        return [Sample(tmp_path / f"{n}", 0, f"course-{n}") for n in names]

    train, val = _sides(recordings(range(60)))
    grown_train, grown_val = _sides(recordings(range(100)))
    assert train <= grown_train and val <= grown_val
    assert 0.2 < len(grown_val) / 100 < 0.3  # the fraction asked for, drawn per recording
    assert _sides(recordings(range(100)), seed=4) != (grown_train, grown_val)


def test_two_sequences_put_one_on_each_side(tmp_path):
    for seed in range(20):
        train, val = _sides([Sample(tmp_path / s, 0, s) for s in "ab"], seed)
        assert len(train) == len(val) == 1


def test_dataset_errors_name_file_and_line(tmp_path):
    (tmp_path / "labels.csv").write_text("frame,label,sequence\nmissing.png,1,a\n")
    with pytest.raises(DatasetError, match=r"labels.csv:2: frame 'missing.png' does not exist"):
        read_dataset(tmp_path)
    (tmp_path / "labels.csv").write_text("frame,label\n")
    with pytest.raises(DatasetError, match="missing column"):
        read_dataset(tmp_path)


def test_write_then_read_round_trips(tmp_path):
    base = write_fisheye_dataset(tmp_path, sequences=2, frames=2, k=1)
    assert read_dataset(tmp_path) == [Sample(s.frame, s.label, s.sequence) for s in base]
    write_dataset(tmp_path / "subset", base[:1])
    assert read_dataset(tmp_path / "subset")[0].frame.resolve() == base[0].frame.resolve()
