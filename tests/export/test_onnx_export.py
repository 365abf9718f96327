import onnx
import pytest
import torch

from export.contracts import default_preprocess, make_contract, steering_table
from export.models import ARCHITECTURES, build_model, config_for, input_shape
from export.onnx_export import (
    ExportError,
    contract_of,
    cpu_session,
    example_inputs,
    export_checked,
    parity_check,
    to_onnx,
)


def _contract(arch):
    config = config_for(arch)
    return config, make_contract(arch, config, default_preprocess(config), trained=False, seed=0, epochs=0)


@pytest.mark.parametrize("arch", ARCHITECTURES)
def test_parity_on_1000_random_inputs_for_every_architecture(arch, tmp_path):
    torch.manual_seed(1)
    config, contract = _contract(arch)
    model = build_model(config)
    out = tmp_path / f"{arch}.onnx"
    proto, parity = export_checked(model, input_shape(config), contract, out)
    assert parity.samples == 1000 and parity.max_abs_diff <= 1e-4 and parity.argmax_agreement == 1.0
    assert contract_of(onnx.load(out), str(out)) == contract_of(proto, "proto")
    # The batch axis stays dynamic: the runtime feeds 1, the parity check 100.
    session = cpu_session(onnx.load(out))
    feed = {name: tensor.numpy() for name, tensor in example_inputs(contract, input_shape(config), 1).items()}
    assert list(feed) == [i.name for i in session.get_inputs()]  # the frame, then the contract's extra inputs
    assert session.run(None, feed)[0].shape == (1, config.classes)


def test_a_model_that_disagrees_is_not_written(tmp_path, monkeypatch):
    config, contract = _contract("model1")
    other = to_onnx(build_model(config), input_shape(config), contract)  # different random weights
    monkeypatch.setattr("export.onnx_export.to_onnx", lambda *args: other)
    out = tmp_path / "m.onnx"
    with pytest.raises(ExportError, match="parity check failed"):
        export_checked(build_model(config), input_shape(config), contract, out)
    assert not out.exists() and not list(tmp_path.iterdir())


def test_parity_check_detects_a_wrong_graph():
    config, contract = _contract("scooter")
    a, b = build_model(config), build_model(config)
    result = parity_check(a, to_onnx(b, input_shape(config), contract), input_shape(config), samples=100)
    assert not result.ok and result.max_abs_diff > 1e-4


def test_steering_tables_follow_rep_103():
    assert steering_table(config_for("model2", 7)) == (-90.0, -60.0, -30.0, 0.0, 30.0, 60.0, 90.0)
    assert steering_table(config_for("model2", 3)) == (-90.0, 0.0, 90.0)
    assert steering_table(config_for("scooter")) == tuple(float(d) for d in range(-5, 6))
