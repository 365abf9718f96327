import cv2
import numpy as np
import onnx
import pytest

from export.augment import Augmentation
from export.contracts import default_preprocess
from export.data import read_dataset
from export.models import config_for
from export.onnx_export import contract_of, cpu_session
from export.train import TrainOptions, preprocess_all, train
from runtime.preprocess import ImagePreprocessor

from .synthetic import write_command_dataset, write_depth_dataset


@pytest.fixture(autouse=True)
def fewer_parity_samples(monkeypatch):
    """These tests check training; test_onnx_export.py checks the exporter's parity on 1000 inputs."""
    monkeypatch.setattr("export.onnx_export.PARITY_SAMPLES", 100)


def test_tiny_training_lowers_the_loss_and_writes_a_loadable_model(trained_model1, fisheye_dataset):
    result, out = trained_model1
    losses = [e.train_loss for e in result.history]
    assert losses[-1] < losses[0]
    assert (out / "checkpoint.pt").is_file() and result.onnx_path == out / "model.onnx"
    model = onnx.load(result.onnx_path)
    contract = contract_of(model, "model.onnx")
    assert contract.provenance.trained is True
    assert contract.provenance.epochs == 3
    assert len(contract.provenance.dataset_sha256) == 64
    assert 0.0 <= contract.provenance.metrics["val_accuracy"] <= 1.0
    assert len(contract.provenance.metrics["confusion"]) == 7
    assert contract.preprocess.std != (1.0, 1.0, 1.0)  # measured on the training split
    # The model drives from the contract alone: preprocess a frame, run it, get a class.
    sample = read_dataset(fisheye_dataset)[0]
    tensor = ImagePreprocessor(contract.preprocess)(cv2.imread(str(sample.frame)))
    logits = cpu_session(model).run(None, {"input": tensor})[0]
    assert logits.shape == (1, 7) and np.isfinite(logits).all()


def test_the_validation_metrics_are_the_shipped_weights_own(trained_model1, fisheye_dataset):
    """The best epoch's validation is reused, not run again: it must be that of the weights kept."""
    result, _ = trained_model1
    model = onnx.load(result.onnx_path)
    metrics = contract_of(model, "model.onnx").provenance.metrics
    best = min(result.history, key=lambda e: e.val_loss)
    assert metrics["best_epoch"] == best.epoch and metrics["val_loss"] == best.val_loss
    preprocess = ImagePreprocessor(contract_of(model, "model.onnx").preprocess)
    held_out = [s for s in read_dataset(fisheye_dataset) if s.sequence in metrics["val_sequences"]]
    assert len(held_out) == metrics["val_frames"]
    session = cpu_session(model)
    confusion = np.zeros((7, 7), dtype=np.int64)
    for sample in held_out:
        logits = session.run(None, {"input": preprocess(cv2.imread(str(sample.frame)))})[0]
        confusion[sample.label, int(logits.argmax())] += 1
    assert confusion.tolist() == metrics["confusion"]
    assert np.trace(confusion) / len(held_out) == pytest.approx(metrics["val_accuracy"])


def test_the_training_accuracy_is_measured_on_an_even_spread_of_the_frames(fisheye_dataset, tmp_path, monkeypatch):
    monkeypatch.setattr("export.train.TRAIN_ACCURACY_FRAMES", 5)
    result = train(read_dataset(fisheye_dataset), TrainOptions(arch="model1", epochs=1, lr=0.01), tmp_path)
    metrics = contract_of(onnx.load(result.onnx_path), "model.onnx").provenance.metrics
    assert metrics["train_frames"] > 5 and metrics["train_accuracy_frames"] == 5
    assert round(metrics["train_accuracy"] * 5, 6).is_integer()


def test_resume_continues_the_same_run(fisheye_dataset, tmp_path):
    samples = read_dataset(fisheye_dataset)
    first = train(samples, TrainOptions(arch="model1", epochs=1, lr=0.01), tmp_path)
    resumed = train(samples, TrainOptions(arch="model1", epochs=2), tmp_path, resume=tmp_path / "checkpoint.pt")
    assert [e.epoch for e in resumed.history] == [1, 2]
    assert resumed.history[0] == first.history[0]
    assert resumed.history[1].lr == 0.01  # options came from the checkpoint


def test_resume_refuses_another_architecture(trained_model1, fisheye_dataset, tmp_path):
    result, _ = trained_model1
    with pytest.raises(ValueError, match="is a model1 run"):
        train(read_dataset(fisheye_dataset), TrainOptions(arch="model2", epochs=4), tmp_path, result.checkpoint_path)


def test_resume_refuses_other_data(trained_model1, tmp_path):
    result, _ = trained_model1
    other = write_depth_dataset(tmp_path / "depth", sequences=2, frames=4, classes=7)
    with pytest.raises(ValueError, match="trained on other data"):
        train(other, TrainOptions(arch="model1", epochs=4), tmp_path / "b", resume=result.checkpoint_path)


def test_scooter_trains_on_depth(tmp_path):
    samples = write_depth_dataset(tmp_path / "depth", sequences=3, frames=12, classes=11)
    result = train(samples, TrainOptions(arch="scooter", epochs=2, lr=0.01), tmp_path / "out")
    contract = contract_of(onnx.load(result.onnx_path), "scooter")
    assert contract.preprocess.kind == "depth" and contract.preprocess.clip_m == 15.0
    assert contract.classes == 11


def test_labels_outside_the_classes_are_refused(fisheye_dataset, tmp_path):
    with pytest.raises(ValueError, match=r"outside 0\.\.2"):
        train(read_dataset(fisheye_dataset), TrainOptions(arch="model1", classes=3, epochs=1), tmp_path)


def test_augmented_training_says_so_in_the_contract(fisheye_dataset, tmp_path):
    options = TrainOptions(arch="model1", epochs=1, lr=0.01, augmentation=Augmentation(mirror=True, colour_jitter=0.5))
    result = train(read_dataset(fisheye_dataset), options, tmp_path)
    data = contract_of(onnx.load(result.onnx_path), "model.onnx").provenance.data
    assert data["augmentation"] == {"mirror": True, "colour_jitter": 0.5, "hide_command": 0.0}
    again = TrainOptions(arch="model1", epochs=2)
    resumed = train(read_dataset(fisheye_dataset), again, tmp_path, resume=result.checkpoint_path)
    data = contract_of(onnx.load(resumed.onnx_path), "model.onnx").provenance.data
    assert data["augmentation"] == {"mirror": True, "colour_jitter": 0.5, "hide_command": 0.0}  # the run's own


def test_a_command_network_trains_with_hidden_commands_and_says_so(tmp_path):
    samples = write_command_dataset(tmp_path / "data", sequences=4, frames=12)
    options = TrainOptions(arch="maze_command", epochs=1, lr=0.01, augmentation=Augmentation(hide_command=0.5))
    result = train(samples, options, tmp_path / "out")
    contract = contract_of(onnx.load(result.onnx_path), "model.onnx")
    assert [extra.source for extra in contract.extra_inputs] == ["previous_command"]
    assert contract.provenance.data["augmentation"]["hide_command"] == 0.5


def _preprocessing_fails(*_: object) -> None:
    raise AssertionError("frames were preprocessed before the options were refused")


def test_a_command_network_refuses_the_mirror_before_preprocessing(tmp_path, monkeypatch):
    samples = write_command_dataset(tmp_path / "data", sequences=2, frames=4)
    options = TrainOptions(arch="maze_command", epochs=1, augmentation=Augmentation(mirror=True))
    monkeypatch.setattr("export.train.preprocess_all", _preprocessing_fails)
    with pytest.raises(ValueError, match="mirror would not follow"):
        train(samples, options, tmp_path / "out")


def test_hiding_a_command_from_a_network_without_one_is_refused_before_preprocessing(
    fisheye_dataset, tmp_path, monkeypatch
):
    options = TrainOptions(arch="model1", epochs=1, augmentation=Augmentation(hide_command=0.5))
    monkeypatch.setattr("export.train.preprocess_all", _preprocessing_fails)
    with pytest.raises(ValueError, match="no previous command"):
        train(read_dataset(fisheye_dataset), options, tmp_path)


def test_a_model_trained_on_frames_standardised_one_by_one_says_so_and_drives(fisheye_dataset, tmp_path):
    options = TrainOptions(arch="model1", epochs=1, lr=0.01, standardise="frame")
    result = train(read_dataset(fisheye_dataset), options, tmp_path)
    model = onnx.load(result.onnx_path)
    contract = contract_of(model, "model.onnx")
    assert contract.preprocess.standardise == "frame"
    # after each frame's own standardising, the training set's statistics are near 0 and 1
    np.testing.assert_allclose(contract.preprocess.mean, 0.0, atol=0.05)
    np.testing.assert_allclose(contract.preprocess.std, 1.0, atol=0.05)
    frame = cv2.imread(str(read_dataset(fisheye_dataset)[0].frame))
    logits = cpu_session(model).run(None, {"input": ImagePreprocessor(contract.preprocess)(frame)})[0]
    assert np.isfinite(logits).all()


def test_a_model_trained_on_contrast_with_its_own_sky_mask_and_lens_circle_says_so(fisheye_dataset, tmp_path):
    options = TrainOptions(
        arch="model1", epochs=1, lr=0.01, standardise="contrast", mask_radius_px=36, lens_radius_px=50
    )
    contract = contract_of(onnx.load(train(read_dataset(fisheye_dataset), options, tmp_path).onnx_path), "model.onnx")
    pre = contract.preprocess
    assert (pre.standardise, pre.mask_radius_px, pre.lens_radius_px) == ("contrast", 36, 50)
    np.testing.assert_allclose(contract.preprocess.mean, 0.0, atol=0.05)
    np.testing.assert_allclose(contract.preprocess.std, 1.0, atol=0.05)


@pytest.mark.parametrize(
    ("arch", "options", "error"),
    [
        ("model2", {"mask_radius_px": 51}, "radius must be from 0 to 50 px, got 51"),
        ("model2", {"mask_radius_px": 36, "lens_radius_px": 36}, "above the sky mask's \\(36\\) and at most 50 px"),
        ("model2", {"lens_radius_px": 51}, "at most 50 px, got 51"),
        ("maze", {"mask_radius_px": 10}, "only a fisheye input has a sky disc"),
        ("maze", {"lens_radius_px": 10}, "and a lens circle"),
    ],
)
def test_a_preprocessing_the_input_cannot_have_is_refused(arch, options, error):
    with pytest.raises(ValueError, match=error):
        default_preprocess(config_for(arch), **options)


def test_depth_has_no_colour_to_standardise_per_frame(tmp_path):
    options = TrainOptions(arch="scooter", epochs=1, standardise="frame")
    with pytest.raises(ValueError, match="no colour to standardise per frame"):
        train(write_depth_dataset(tmp_path / "data", sequences=2, frames=4, classes=11), options, tmp_path / "out")


def test_a_run_started_from_a_model_begins_with_its_weights_and_preprocessing(
    trained_model1, fisheye_dataset, tmp_path
):
    before = trained_model1[0]
    samples = read_dataset(fisheye_dataset)
    # A learning rate too small to move a weight: the model made is the one it started from.
    options = TrainOptions(arch="model1", epochs=1, lr=1e-12)
    started = train(samples, options, tmp_path, start=before.checkpoint_path)
    old, new = (contract_of(onnx.load(p), "model.onnx") for p in (before.onnx_path, started.onnx_path))
    assert (new.preprocess.mean, new.preprocess.std) == (old.preprocess.mean, old.preprocess.std)
    assert new.provenance.data["started_from"] == {"dataset_sha256": old.provenance.dataset_sha256, "epochs": 3}
    tensor = ImagePreprocessor(new.preprocess)(cv2.imread(str(samples[0].frame)))
    logits = [cpu_session(onnx.load(p)).run(None, {"input": tensor})[0] for p in (before.onnx_path, started.onnx_path)]
    np.testing.assert_allclose(logits[1], logits[0], rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize(
    ("options", "resume", "error"),
    [
        (TrainOptions(arch="model2", epochs=1), False, "is a model1 run with 7 classes; train it as that"),
        (TrainOptions(arch="model1", epochs=1, standardise="frame"), False, "other preprocessing"),
        (TrainOptions(arch="model1", epochs=4), True, "give one of them"),
    ],
)
def test_a_start_it_cannot_train_on_from_is_refused(trained_model1, fisheye_dataset, tmp_path, options, resume, error):
    checkpoint = trained_model1[0].checkpoint_path
    with pytest.raises(ValueError, match=error):
        train(read_dataset(fisheye_dataset), options, tmp_path, resume=checkpoint if resume else None, start=checkpoint)


def test_navrun_train_starts_from_a_checkpoint_and_refuses_a_resume_beside_it(
    trained_model1, fisheye_dataset, tmp_path, capsys
):
    from runtime import cli

    checkpoint = str(trained_model1[0].checkpoint_path)
    common = ["train", "--data", str(fisheye_dataset), "--arch", "model1", "--epochs", "1", "--start", checkpoint]
    assert cli.main([*common, "--out", str(tmp_path / "a")]) == 0
    started = contract_of(onnx.load(tmp_path / "a" / "model.onnx"), "model.onnx").provenance.data["started_from"]
    assert started["epochs"] == 3
    capsys.readouterr()
    assert cli.main([*common, "--out", str(tmp_path / "b"), "--resume", checkpoint]) == 2
    assert capsys.readouterr().err.strip() == (
        "navrun train: resume continues a run, start begins one from another: give one of them"
    )


def test_every_frame_is_preprocessed_as_the_runtime_does_in_the_order_given(fisheye_dataset):
    samples = read_dataset(fisheye_dataset)[::-1]  # not the order they were written in
    spec = default_preprocess(config_for("model2"), standardise="chroma_axes", mask_radius_px=36, lens_radius_px=50)
    one_by_one = [ImagePreprocessor(spec)(cv2.imread(str(s.frame))).copy() for s in samples]
    np.testing.assert_array_equal(preprocess_all(samples, spec), np.concatenate(one_by_one))
