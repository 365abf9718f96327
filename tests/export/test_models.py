"""Architectures against Table 1 of "Uncalibrated Spherical Images", in PyTorch and in the exported ONNX."""

import subprocess
import sys
from pathlib import Path

import onnx
import pytest
import torch
from torch import nn

from export.models import ScooterConfig, SphericalConfig, SphericalNet, build_model, config_for
from export.onnx_export import contract_of

TABLE_1 = [(32, 98, 98), (32, 49, 49), (32, 46, 46), (32, 23, 23), (32, 20, 20), (32, 10, 10), (32, 7, 7), (32, 3, 3)]


@pytest.mark.parametrize("variant", ["giusti", "model1", "model2"])
def test_every_intermediate_size_equals_table_1(variant):
    model = SphericalNet(SphericalConfig(variant=variant)).eval()
    shapes = []
    hooks = [m.register_forward_hook(lambda _m, _i, o: shapes.append(tuple(o.shape[1:])))
             for m in model.modules() if isinstance(m, nn.Conv2d | nn.MaxPool2d | nn.Linear)]  # fmt: skip
    model(torch.zeros(1, 3, 101, 101))
    for hook in hooks:
        hook.remove()
    assert shapes == [*TABLE_1, (200,), (7,)]
    assert model.classifier[1].in_features == 288


def test_variants_differ_only_in_activation():
    def kinds(variant):
        return [type(m).__name__ for m in SphericalNet(SphericalConfig(variant=variant)).modules()]

    assert "Tanh" in kinds("giusti") and "ReLU" in kinds("model1")
    assert {"BatchNorm2d", "PReLU"} <= set(kinds("model2"))
    prelu = [m for m in SphericalNet(SphericalConfig(variant="model2")).modules() if isinstance(m, nn.PReLU)]
    assert all(m.num_parameters == 1 for m in prelu)  # one shared parameter, as in the Torch7 code


def test_model2_size_matches_the_paper():
    params = sum(p.numel() for p in build_model(config_for("model2")).parameters())
    assert 105_000 < params < 115_000  # "about 110 k parameters"


@pytest.mark.parametrize(("classes", "k"), [(3, 1), (5, 2), (7, 3)])
def test_spherical_classes_are_2k_plus_1(classes, k):
    config = config_for("model1", classes)
    assert config.k == k
    assert build_model(config)(torch.zeros(2, 3, 101, 101)).shape == (2, classes)


def test_bad_class_counts_are_refused():
    with pytest.raises(ValueError, match="3, 5 or 7"):
        config_for("model2", 9)
    with pytest.raises(ValueError, match="unknown architecture"):
        config_for("resnet")


def test_scooter_net_takes_48x64_depth_and_gives_11_classes():
    model = build_model(ScooterConfig()).eval()
    assert model(torch.zeros(3, 1, 48, 64)).shape == (3, 11)


def _conv_pool_shapes(path: Path) -> list[tuple[int, ...]]:
    inferred = onnx.shape_inference.infer_shapes(onnx.load(path))
    shapes = {
        v.name: tuple(d.dim_value for d in v.type.tensor_type.shape.dim[1:])
        for v in [*inferred.graph.value_info, *inferred.graph.output]
    }
    return [shapes[n.output[0]] for n in inferred.graph.node if n.op_type in ("Conv", "MaxPool")]


def test_cli_export_of_model2_matches_table_1_under_onnx_shape_inference(tmp_path):
    out = tmp_path / "m.onnx"
    navrun = str(Path(sys.executable).with_name("navrun"))
    result = subprocess.run(
        [navrun, "export", "--arch", "model2", "--classes", "7", "--untrained", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert _conv_pool_shapes(out) == TABLE_1
    model = onnx.load(out)
    assert model.opset_import[0].version >= 17
    onnx.checker.check_model(model, full_check=True)
    contract = contract_of(model, str(out))
    assert contract.arch == "model2" and contract.classes == 7
    assert contract.provenance.trained is False
    assert "untrained" in result.stderr
