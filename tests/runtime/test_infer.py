from dataclasses import replace

import numpy as np
import onnx
import pytest

from profiles import load_profile
from profiles.loader import PROFILE_DIR
from runtime.contract import CONTRACT_KEY, ExtraInputSpec, StateSpec
from runtime.errors import ContractError, ModelError
from runtime.infer import ModelRunner, check_contract, decode, model_path


def test_the_bundled_models_fit_their_profiles_and_run():
    for name in ("spherical", "scooter", "maze", "goal"):
        profile = load_profile(name)
        runner = ModelRunner(model_path(profile), profile)
        assert runner.providers[-1] == "CPUExecutionProvider"
        assert runner.contract.provenance.trained is True
        shape = (1, *runner.contract.input.shape[1:])
        if runner.needs_goal:
            runner.set_goal(np.zeros(shape, np.float32))
        logits = runner.run(np.zeros(shape, np.float32))
        assert logits.shape == (1, len(profile.steering.classes_deg))


def test_a_profile_and_model_that_do_not_match_give_one_clear_error():
    spherical = load_profile("spherical")
    scooter_model = ModelRunner(model_path(load_profile("scooter")), load_profile("scooter")).contract
    with pytest.raises(ContractError, match="takes depth input, profile spherical gives image"):
        check_contract(scooter_model, spherical, "scooter.onnx")
    contract = ModelRunner(model_path(spherical), spherical).contract
    narrow = replace(spherical, steering=replace(spherical.steering, classes_deg=(-90.0, 0.0, 90.0)))
    with pytest.raises(
        ContractError, match=r"does not fit profile spherical: steering.classes_deg: profile \[-90.0, 0.0, 90.0\]"
    ):
        check_contract(contract, narrow, "spherical.onnx")
    sized = replace(spherical, preprocess=replace(spherical.preprocess, width=64, mask_radius_px=10))
    with pytest.raises(ContractError, match=r"preprocess\.width: profile 64, model 101; preprocess\.mask_radius_px"):
        check_contract(contract, sized, "spherical.onnx")
    per_frame = replace(spherical, preprocess=replace(spherical.preprocess, standardise="frame"))
    with pytest.raises(ContractError, match=r"preprocess\.standardise: profile 'frame', model 'chroma_axes'"):
        check_contract(contract, per_frame, "spherical.onnx")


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
    decision = decode(np.array([[0.0, 3.0, 1.0]], np.float32))
    assert decision.class_index == 1 and decision.finite and 0.5 < decision.confidence < 1.0
    assert not decode(np.array([[0.0, np.nan, 1.0]], np.float32)).finite
    assert not decode(np.array([[0.0, np.inf, 1.0]], np.float32)).finite
    assert not decode(np.array([[0.0, -np.inf, 1.0]], np.float32)).finite


def test_decide_agrees_with_numpy_argmax_and_softmax():
    rng = np.random.default_rng(3)
    for logits in [*rng.normal(0, 4, (200, 1, 7)).astype(np.float32), np.array([[2.0, 5.0, 5.0, 1.0]], np.float32)]:
        decision = decode(logits)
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


PREVIOUS = ExtraInputSpec("previous_command", "previous_command", ("batch", 7))
GOAL = ExtraInputSpec("goal", "goal_image", ("batch", 3, 101, 101))


def _model_with_extra_inputs(tmp_path, extras=(PREVIOUS, GOAL), graph_inputs=("previous_command", "goal")):
    """Spherical's contract with extra inputs: logits = previous_command + mean(goal) for each class.
    The frame is read (its mean times 0), so the graph takes it as the runtime feeds it."""
    from onnx import TensorProto, helper

    profile = load_profile("spherical")
    contract = replace(ModelRunner(model_path(profile), profile).contract, extra_inputs=tuple(extras))
    nodes = [
        helper.make_node("ReduceMean", ["goal"], ["g4"], axes=[1, 2, 3], keepdims=1),
        helper.make_node("Reshape", ["g4", "shape11"], ["g"]),
        helper.make_node("ReduceMean", ["input"], ["f4"], axes=[1, 2, 3], keepdims=1),
        helper.make_node("Reshape", ["f4", "shape11"], ["f"]),
        helper.make_node("Mul", ["f", "zero"], ["f0"]),
        helper.make_node("Add", ["previous_command", "g"], ["pg"]),
        helper.make_node("Add", ["pg", "f0"], ["logits"]),
    ]
    constants = [
        helper.make_tensor("shape11", TensorProto.INT64, [2], [1, 1]),
        helper.make_tensor("zero", TensorProto.FLOAT, [], [0.0]),
    ]
    shapes = {"input": [1, 3, 101, 101], "previous_command": [1, 7], "goal": [1, 3, 101, 101]}
    graph = helper.make_graph(
        nodes,
        "extra_inputs",
        [helper.make_tensor_value_info(n, TensorProto.FLOAT, shapes[n]) for n in ("input", *graph_inputs)],
        [helper.make_tensor_value_info("logits", TensorProto.FLOAT, [1, 7])],
        initializer=constants,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    helper.set_model_props(model, {CONTRACT_KEY: contract.to_json()})
    path = tmp_path / "extra.onnx"
    onnx.save(model, path)
    return ModelRunner(path, profile)


def test_the_previous_command_is_fed_one_hot_and_reset_to_none(tmp_path):
    runner = _model_with_extra_inputs(tmp_path)
    frame = np.zeros((1, 3, 101, 101), np.float32)
    runner.set_goal(np.full_like(frame, 0.5))
    runner.warm_up(frame, 1)
    assert np.allclose(runner.run(frame), 0.5)  # no previous command: all zeros
    runner.feed_back(2)
    expected = np.full((1, 7), 0.5, np.float32)
    expected[0, 2] = 1.5
    assert np.allclose(runner.run(frame), expected)
    runner.feed_back(6)
    assert int(np.argmax(runner.run(frame))) == 6  # one-hot: the old class is gone
    runner.reset_state()
    assert np.allclose(runner.run(frame), 0.5)


def test_a_model_that_needs_a_goal_refuses_to_start_without_one(tmp_path):
    runner = _model_with_extra_inputs(tmp_path)
    with pytest.raises(ModelError, match="goal image and none is set"):
        runner.warm_up(np.zeros((1, 3, 101, 101), np.float32), 1)
    with pytest.raises(ModelError, match="must preprocess to"):
        runner.set_goal(np.zeros((1, 1, 101, 101), np.float32))


def test_inputs_the_contract_and_the_model_disagree_on_are_refused(tmp_path):
    with pytest.raises(ContractError, match=r"model inputs \['goal'\] are not in its contract"):
        _model_with_extra_inputs(tmp_path, extras=(PREVIOUS,))
    unfed = ExtraInputSpec("goal2", "goal_image", ("batch", 3, 101, 101))
    with pytest.raises(ContractError, match=r"the contract feeds inputs \['goal2'\] the model does not have"):
        _model_with_extra_inputs(tmp_path, extras=(PREVIOUS, GOAL, unfed))
    bad = ExtraInputSpec("previous_command", "previous_command", ("batch", 5))
    with pytest.raises(ContractError, match=r"must be float32 \['batch', 7\], got float32 \['batch', 5\]"):
        _model_with_extra_inputs(tmp_path, extras=(bad, GOAL))


def test_the_profiles_goal_image_is_preprocessed_as_a_frame_is(tmp_path):
    import cv2

    from runtime.goal import set_goal_from_profile
    from runtime.pipeline import Pipeline
    from runtime.preprocess import preprocessor_for

    runner = _model_with_extra_inputs(tmp_path)
    pipeline = Pipeline([("model", runner)])
    profile = replace(load_profile("spherical"), source=str(tmp_path / "p.toml"))
    preprocess = preprocessor_for(runner.contract.preprocess)
    with pytest.raises(ModelError, match=r"set model\.goal_image"):
        set_goal_from_profile(pipeline, profile, preprocess)
    profile = replace(profile, model=replace(profile.model, goal_image="goal.png"))
    with pytest.raises(ModelError, match=r"goal.png does not exist"):
        set_goal_from_profile(pipeline, profile, preprocess)
    view = np.random.default_rng(0).integers(0, 256, (202, 202, 3), np.uint8)
    cv2.imwrite(str(tmp_path / "goal.png"), view)
    assert set_goal_from_profile(pipeline, profile, preprocess) == tmp_path / "goal.png"
    frame = np.zeros((1, 3, 101, 101), np.float32)
    expected = float(preprocess(view).mean())
    preprocess(np.zeros_like(view))  # the buffer is reused: the runner must hold its own copy
    assert np.allclose(runner.run(frame), expected, atol=1e-5)
