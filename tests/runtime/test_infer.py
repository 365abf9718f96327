from dataclasses import replace

import numpy as np
import onnx
import pytest

from profiles import load_profile
from profiles.loader import PROFILE_DIR
from runtime.contract import CONTRACT_KEY, StateSpec
from runtime.errors import ContractError, ModelError
from runtime.infer import ModelRunner, check_contract, decide, model_path


def test_the_bundled_models_fit_their_profiles_and_run():
    for name in ("spherical", "scooter"):
        profile = load_profile(name)
        runner = ModelRunner(model_path(profile), profile)
        assert runner.providers[-1] == "CPUExecutionProvider"
        assert runner.contract.provenance.trained is True
        shape = (1, *runner.contract.input.shape[1:])
        logits = runner.run(np.zeros(shape, np.float32))
        assert logits.shape == (1, len(profile.steering.classes_deg))


def test_a_profile_and_model_that_do_not_match_give_one_clear_error():
    spherical = load_profile("spherical")
    scooter_model = ModelRunner(model_path(load_profile("scooter")), load_profile("scooter")).contract
    with pytest.raises(ContractError, match="takes depth input, profile spherical gives image"):
        check_contract(scooter_model, spherical, "scooter.onnx")
    contract = ModelRunner(model_path(spherical), spherical).contract
    narrow = replace(spherical, steering=replace(spherical.steering, classes_deg=(-90.0, 0.0, 90.0)))
    with pytest.raises(ContractError, match=r"does not fit profile spherical: steering: profile \[-90.0, 0.0, 90.0\]"):
        check_contract(contract, narrow, "spherical.onnx")
    sized = replace(spherical, preprocess=replace(spherical.preprocess, width=64, mask_radius_px=10))
    with pytest.raises(ContractError, match=r"preprocess\.width: profile 64, model 101; preprocess\.mask_radius_px"):
        check_contract(contract, sized, "spherical.onnx")


def _without_contract(tmp_path):
    model = onnx.load(PROFILE_DIR / "spherical.onnx")
    for entry in list(model.metadata_props):
        if entry.key == CONTRACT_KEY:
            model.metadata_props.remove(entry)
    path = tmp_path / "bare.onnx"
    onnx.save(model, path)
    return path


def test_a_model_without_a_contract_is_refused(tmp_path):
    with pytest.raises(ContractError, match="carries no navrun contract"):
        ModelRunner(_without_contract(tmp_path), load_profile("spherical"))


def test_an_explicit_profile_override_runs_a_model_without_a_contract(tmp_path):
    profile = load_profile("spherical", sets=["model.contract_from_profile=true"])
    runner = ModelRunner(_without_contract(tmp_path), profile)
    assert runner.contract.preprocess == profile.preprocess
    assert runner.contract.output.steering_deg == profile.steering.classes_deg


def test_missing_or_broken_model_files(tmp_path):
    profile = load_profile("spherical")
    with pytest.raises(ModelError, match="does not exist"):
        ModelRunner(tmp_path / "none.onnx", profile)
    (tmp_path / "junk.onnx").write_bytes(b"not a model")
    with pytest.raises(ModelError, match="cannot be loaded"):
        ModelRunner(tmp_path / "junk.onnx", profile)


def test_decide_takes_argmax_and_flags_non_finite_outputs():
    decision = decide(np.array([[0.0, 3.0, 1.0]], np.float32))
    assert decision.class_index == 1 and decision.finite and 0.5 < decision.confidence < 1.0
    assert not decide(np.array([[0.0, np.nan, 1.0]], np.float32)).finite
    assert not decide(np.array([[0.0, np.inf, 1.0]], np.float32)).finite
    assert not decide(np.array([[0.0, -np.inf, 1.0]], np.float32)).finite


def test_decide_agrees_with_numpy_argmax_and_softmax():
    rng = np.random.default_rng(3)
    for logits in [*rng.normal(0, 4, (200, 1, 7)).astype(np.float32), np.array([[2.0, 5.0, 5.0, 1.0]], np.float32)]:
        decision = decide(logits)
        softmax = np.exp(logits[0] - logits[0].max()) / np.exp(logits[0] - logits[0].max()).sum()
        assert decision.class_index == int(logits[0].argmax())  # the first of equal maxima too
        assert decision.confidence == pytest.approx(float(softmax.max()), rel=1e-6)


def test_a_model_whose_output_width_differs_from_the_steering_table_is_refused_at_start(tmp_path):
    profile = load_profile(
        "spherical", sets=["model.contract_from_profile=true", "steering.classes_deg=[-60, -30, 0, 30, 60]"]
    )
    with pytest.raises(ContractError, match=r"gives 7 class scores, but profile spherical steers with 5") as info:
        ModelRunner(_without_contract(tmp_path), profile)
    assert "\n" not in str(info.value)


def _stateful_model(tmp_path):
    """Spherical's contract plus a state h (1, 4): h_out = h_in + sqrt(mean(input)), and logits =
    mean(input) for each class. A negative frame makes the state NaN while the logits stay finite."""
    from onnx import TensorProto, helper

    profile = load_profile("spherical")
    contract = replace(ModelRunner(model_path(profile), profile).contract, state=(StateSpec("h_in", "h_out", (1, 4)),))
    nodes = [
        helper.make_node("ReduceMean", ["input"], ["m4"], axes=[1, 2, 3], keepdims=1),
        helper.make_node("Reshape", ["m4", "shape11"], ["m"]),
        helper.make_node("Expand", ["m", "shape17"], ["logits"]),
        helper.make_node("Sqrt", ["m"], ["root"]),
        helper.make_node("Add", ["h_in", "root"], ["h_out"]),
    ]
    constants = [
        helper.make_tensor("shape11", TensorProto.INT64, [2], [1, 1]),
        helper.make_tensor("shape17", TensorProto.INT64, [2], [1, 7]),
    ]
    graph = helper.make_graph(
        nodes,
        "stateful",
        [
            helper.make_tensor_value_info("input", TensorProto.FLOAT, [1, 3, 101, 101]),
            helper.make_tensor_value_info("h_in", TensorProto.FLOAT, [1, 4]),
        ],
        [
            helper.make_tensor_value_info("logits", TensorProto.FLOAT, [1, 7]),
            helper.make_tensor_value_info("h_out", TensorProto.FLOAT, [1, 4]),
        ],
        initializer=constants,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    helper.set_model_props(model, {CONTRACT_KEY: contract.to_json()})
    path = tmp_path / "stateful.onnx"
    onnx.save(model, path)
    return ModelRunner(path, profile)


def test_a_non_finite_recurrent_state_is_never_fed_back(tmp_path):
    runner = _stateful_model(tmp_path)
    frame = np.full((1, 3, 101, 101), 4.0, np.float32)
    assert np.allclose(runner.run(frame), 4.0) and np.allclose(runner._state["h_in"], 2.0)  # sqrt(4)
    # A frame that makes the state NaN: the logits alone (-1) would look fine, and the NaN state
    # would then be fed back on every later tick. Instead this call's output is NaN: a safe stop.
    assert np.isnan(runner.run(-frame)).all()
    assert np.all(runner._state["h_in"] == 0.0)  # the state starts again from zero
    assert np.allclose(runner.run(frame), 4.0) and np.allclose(runner._state["h_in"], 2.0)
