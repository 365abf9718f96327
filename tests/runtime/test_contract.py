import json

import pytest

from runtime.contract import (
    CONTRACT_KEY,
    DepthPreprocess,
    ImagePreprocess,
    ModelContract,
    OutputSpec,
    Provenance,
    TensorSpec,
    read_contract,
)
from runtime.errors import ContractError


def contract(**changes):
    base = ModelContract(
        arch="model2",
        arch_config={"type": "SphericalConfig", "k": 3},
        input=TensorSpec("input", "NCHW", ("batch", 3, 101, 101), "float32"),
        preprocess=ImagePreprocess("image", 101, 101, "area", "yuv", 25, (0.4, 0.5, 0.5), (0.2, 0.05, 0.05)),
        output=OutputSpec("logits", "logits", (-90.0, -60.0, -30.0, 0.0, 30.0, 60.0, 90.0)),
        provenance=Provenance(trained=True, seed=1, epochs=12, dataset_sha256="ab" * 32, metrics={"val": 0.8}),
    )
    return ModelContract(**{**base.__dict__, **changes})


def test_round_trip():
    original = contract()
    assert ModelContract.from_json(original.to_json()) == original
    depth = contract(
        arch="scooter",
        input=TensorSpec("input", "NCHW", ("batch", 1, 48, 64), "float32"),
        preprocess=DepthPreprocess("depth", 64, 48, "nearest", 15.0),
    )
    assert ModelContract.from_json(depth.to_json()) == depth


def test_read_from_metadata():
    assert read_contract({CONTRACT_KEY: contract().to_json()}, "m.onnx").classes == 7


def test_a_model_without_a_contract_is_one_clear_error():
    with pytest.raises(ContractError, match=r"carries no navrun contract.*navrun export"):
        read_contract({"producer": "x"}, "m.onnx")


def _broken(mutate):
    data = json.loads(contract().to_json())
    mutate(data)
    return json.dumps(data)


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d.pop("output"), "missing key 'output'"),
        (lambda d: d["preprocess"].update(colour="yuv"), "did you mean 'preprocess.color'"),
        (lambda d: d["preprocess"].update(kind="lidar"), "preprocess.kind must be one of"),
        (lambda d: d["preprocess"].update(width=64), "does not match preprocess"),
        (lambda d: d["preprocess"].update(std=[1.0, 0.0, 1.0]), "std must be positive"),
        (lambda d: d["preprocess"].update(lens_radius_px=20), "lens_radius_px must be above mask_radius_px"),
        (lambda d: d["provenance"].update(trained="yes"), "trained must be bool"),
        (lambda d: d.update(version=99), "contract version 99"),
    ],
)
def test_bad_contracts_are_refused_with_the_reason(mutate, message):
    with pytest.raises(ContractError, match=message) as info:
        ModelContract.from_json(_broken(mutate), "m.onnx")
    assert "\n" not in str(info.value)


def test_not_json():
    with pytest.raises(ContractError, match="not valid JSON"):
        ModelContract.from_json("{", "m.onnx")
