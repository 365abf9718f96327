"""Training the event pipeline from recorded drives of a taught route: both stages trained on what
the runtime will feed them, exported with trained contracts, and run by the runtime as a pair."""

import json

import numpy as np
import pytest

from export.event_models import EventDepthConfig
from export.event_train import EventTrainOptions, load_drives, train_event_pipeline
from export.sim_dataset import make_sim_dataset
from export.sim_recording import tick_of
from profiles import load_profile
from runtime.infer import ModelRunner
from runtime.pipeline import Pipeline
from sim.style import load_style

TINY = EventTrainOptions(depth_epochs=1, path_epochs=2, depth_every=4, batch_size=16, window=8)


@pytest.fixture(scope="module")
def drives(tmp_path_factory):
    """Two teach drives and one held out, on a 3 x 3 maze of the taught site's seed (4 m asked)."""
    folder = tmp_path_factory.mktemp("event-drives")
    profile, style = load_profile("event"), load_style("default")
    for name, seeds in (("teach", [100, 101]), ("held", [190])):
        make_sim_dataset(profile, style, seeds, folder / name, every=1, length_m=4.0)
    return profile, folder


@pytest.fixture(scope="module")
def trained(drives, tmp_path_factory):
    profile, folder = drives
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr("export.onnx_export.PARITY_SAMPLES", 100)  # test_onnx_export.py checks 1000
        models = train_event_pipeline([folder / "teach"], [folder / "held"], profile, TINY,
                                      tmp_path_factory.mktemp("event-models"))  # fmt: skip
    return profile, models


def test_drives_load_in_tick_order_with_voxels_depth_and_labels(drives):
    profile, folder = drives
    loaded = load_drives([folder / "teach"], profile, EventDepthConfig())
    assert len(loaded.bounds) == 2 and loaded.bounds[0][0] == 0 and loaded.bounds[-1][1] == len(loaded)
    for start, end in loaded.bounds:
        ticks = [tick_of(s.frame) for s in loaded.samples[start:end]]
        assert ticks == list(range(len(ticks)))  # every tick, in order
        assert len({s.sequence for s in loaded.samples[start:end]}) == 1
    assert loaded.voxels.shape == (len(loaded), 5, 48, 64) and loaded.voxels.dtype == np.float32
    assert np.count_nonzero(loaded.voxels) > 0
    assert loaded.depth.shape == (len(loaded), 1, 48, 64)
    assert loaded.depth.min() > 0 and loaded.depth.max() <= 1.0  # over max_depth_m, clipped
    assert set(loaded.labels.tolist()) <= {0, 1, 2}


def test_both_stages_export_trained_with_their_metrics(trained):
    _, models = trained
    profile = load_profile("event")
    runners = (
        ModelRunner(models.depth, profile, takes_frames=True, gives_logits=False),
        ModelRunner(models.path, profile, takes_frames=False, gives_logits=True),
    )
    for runner in runners:
        made = runner.contract.provenance
        assert made.trained and made.dataset_sha256 and made.data["held_out"]
    assert 0 < models.depth_metrics["held_out_rmse_m"] < EventDepthConfig().max_depth_m
    assert 0 <= models.path_metrics["held_out_accuracy"] <= 1
    assert np.sum(models.path_metrics["confusion"]) == models.path_metrics["held_out_ticks"]
    assert all(p.ok for p in models.parity)


def test_the_runtime_runs_the_trained_pair_on_a_voxel_grid(trained):
    profile, models = trained
    pipeline = Pipeline([
        ("depth", ModelRunner(models.depth, profile, takes_frames=True, gives_logits=False)),
        ("path", ModelRunner(models.path, profile, takes_frames=False, gives_logits=True)),
    ])  # fmt: skip
    tensor = np.random.default_rng(0).normal(size=(1, 5, 48, 64)).astype(np.float32)
    logits = pipeline.run(tensor)
    assert logits.shape == (1, 3) and np.isfinite(logits).all()


def test_the_trained_pair_drives_a_dagger_round_as_the_runtime_runs_it(trained, tmp_path):
    profile, models = trained
    samples, recorded = make_sim_dataset(profile, load_style("default"), [110], tmp_path / "dagger", every=1,
                                         length_m=4.0, driver=[models.depth, models.path])  # fmt: skip
    assert recorded == len(samples) > 20
    made = json.loads((tmp_path / "dagger" / "dataset.json").read_text())
    assert made["driver"] == "depth.onnx and path.onnx, labelled by the expert"
    assert {s.label for s in samples} <= {0, 1, 2}  # the expert labels what the pair drove into


def test_a_pipeline_profile_is_not_driven_by_one_model(trained, tmp_path):
    profile, models = trained
    with pytest.raises(ValueError, match="profile event runs depth then path: it takes 2 driver models, not 1"):
        make_sim_dataset(profile, load_style("default"), [110], tmp_path, every=1, length_m=4.0,
                         driver=[models.path])  # fmt: skip
