import pytest

from export.data import read_dataset, synthesize_rotations, write_dataset
from export.train import TrainOptions, train

from .synthetic import write_fisheye_dataset


@pytest.fixture(scope="session")
def fisheye_dataset(tmp_path_factory):
    """4 recordings x 6 straight-ahead frames, plus rotated copies for all 7 classes."""
    root = tmp_path_factory.mktemp("fisheye")
    write_fisheye_dataset(root / "base", sequences=4, frames=6, k=3)
    made = synthesize_rotations(read_dataset(root / "base"), root / "syn", k=3, per_frame=6, spread=2.0, seed=0)
    write_dataset(root / "syn", made)
    return root / "syn"


@pytest.fixture(scope="session")
def trained_model1(fisheye_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("trained")
    with pytest.MonkeyPatch.context() as patch:  # the exporter's parity on 1000 inputs is test_onnx_export's
        patch.setattr("export.onnx_export.PARITY_SAMPLES", 100)
        result = train(read_dataset(fisheye_dataset), TrainOptions(arch="model1", epochs=3, lr=0.01), out)
    return result, out
