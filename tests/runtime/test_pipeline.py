"""Pipelines of real ONNX models: the first takes the frame, each later one the output before it."""

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper

from profiles import load_profile
from runtime.contract import CONTRACT_KEY, ModelContract, OutputSpec, TensorPreprocess, TensorSpec
from runtime.errors import ContractError, ModelError
from runtime.infer import ModelRunner, model_path
from runtime.pipeline import load_pipeline

NAVRUN = str(Path(sys.executable).with_name("navrun"))
SCOOTER = load_profile("scooter")
BUNDLED = ModelRunner(model_path(SCOOTER), SCOOTER).contract


def _save(path: Path, nodes, inputs, outputs, contract: ModelContract, constants=()) -> Path:
    graph = helper.make_graph(nodes, path.stem, inputs, outputs, initializer=list(constants))
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    helper.set_model_props(model, {CONTRACT_KEY: contract.to_json()})
    onnx.save(model, path)
    return path


def _depth_stage(folder: Path, out_hw=(48, 64)) -> Path:
    """Stage 1: the scooter's depth frame in, sqrt(depth) out as a tensor (NaN where depth < 0)."""
    contract = replace(BUNDLED, output=OutputSpec("features", "tensor", ()))
    nodes = [helper.make_node("Sqrt", ["input"], ["root"])]
    if out_hw != (48, 64):
        nodes += [helper.make_node("Resize", ["root", "", "", "size"], ["features"], mode="nearest")]
        constants = [helper.make_tensor("size", TensorProto.INT64, [4], [1, 1, *out_hw])]
    else:
        nodes += [helper.make_node("Identity", ["root"], ["features"])]
        constants = []
    return _save(
        folder / "depth.onnx",
        nodes,
        [helper.make_tensor_value_info("input", TensorProto.FLOAT, [1, 1, 48, 64])],
        [helper.make_tensor_value_info("features", TensorProto.FLOAT, [1, 1, *out_hw])],
        contract,
        constants,
    )


def _policy_stage(folder: Path, preprocess=None) -> Path:
    """Stage 2: the mean of its input for every class. NaNs in its input are zeroed first, as a
    model might hide them: only the pipeline's own check can catch them."""
    contract = replace(
        BUNDLED,
        input=TensorSpec("features", "NCHW", ("batch", 1, 48, 64), "float32"),
        preprocess=preprocess or TensorPreprocess("tensor", 64, 48),
    )
    nodes = [
        helper.make_node("IsNaN", ["features"], ["nan"]),
        helper.make_node("Where", ["nan", "zero", "features"], ["clean"]),
        helper.make_node("ReduceMean", ["clean"], ["m4"], axes=[1, 2, 3], keepdims=1),
        helper.make_node("Reshape", ["m4", "shape11"], ["m"]),
        helper.make_node("Expand", ["m", "shape111"], ["logits"]),
    ]
    constants = [
        helper.make_tensor("zero", TensorProto.FLOAT, [], [0.0]),
        helper.make_tensor("shape11", TensorProto.INT64, [2], [1, 1]),
        helper.make_tensor("shape111", TensorProto.INT64, [2], [1, 11]),
    ]
    return _save(
        folder / "policy.onnx",
        nodes,
        [helper.make_tensor_value_info("features", TensorProto.FLOAT, [1, 1, 48, 64])],
        [helper.make_tensor_value_info("logits", TensorProto.FLOAT, [1, 11])],
        contract,
        constants,
    )


def _pipeline_profile(folder: Path, sets=()) -> Path:
    """The scooter profile with a two-model pipeline, a synthetic camera and the simulated controller."""
    text = (Path(SCOOTER.source)).read_text(encoding="utf-8")
    text = text.replace('path = "scooter.onnx"', "")
    text += (
        '\n[[model.stages]]\nname = "depth"\npath = "depth.onnx"\nbudget_ms = 6\n'
        '\n[[model.stages]]\nname = "policy"\npath = "policy.onnx"\nbudget_ms = 4\n'
    )
    profile = folder / "pipeline.toml"
    profile.write_text(text, encoding="utf-8")
    return profile


def test_each_model_feeds_the_next_and_is_timed_on_its_own(tmp_path):
    _depth_stage(tmp_path), _policy_stage(tmp_path)
    pipeline = load_pipeline(load_profile(str(_pipeline_profile(tmp_path))))
    assert pipeline.stage_names == ("depth", "policy")
    frame = np.full((1, 1, 48, 64), 0.25, np.float32)
    assert np.allclose(pipeline.run(frame), 0.5)  # sqrt, then the mean
    assert all(ns > 0 for ns in pipeline.stage_ns())


def test_a_non_finite_tensor_between_models_is_a_non_finite_output(tmp_path):
    _depth_stage(tmp_path), _policy_stage(tmp_path)
    pipeline = load_pipeline(load_profile(str(_pipeline_profile(tmp_path))))
    frame = np.full((1, 1, 48, 64), 0.25, np.float32)
    frame[0, 0, 0, 0] = -1.0  # sqrt gives NaN there, which the policy would quietly zero
    assert np.isnan(pipeline.run(frame)).all()


def test_models_that_do_not_fit_together_are_refused_at_start(tmp_path):
    _depth_stage(tmp_path, out_hw=(24, 32)), _policy_stage(tmp_path)
    profile = load_profile(str(_pipeline_profile(tmp_path)))
    with pytest.raises(ContractError, match=r"model 'depth' gives \[1, 24, 32\], and 'policy' takes \[1, 48, 64\]"):
        load_pipeline(profile)
    _depth_stage(tmp_path), _policy_stage(tmp_path, preprocess=SCOOTER.preprocess)
    with pytest.raises(ContractError, match="takes depth input, the model before it in the pipeline gives tensor"):
        load_pipeline(profile)
    with pytest.raises(ModelError, match="this pipeline's models are depth, policy; replace one with --model NAME="):
        load_pipeline(profile, "other.onnx")


def test_model_name_equals_file_replaces_one_stage_of_a_pipeline(tmp_path):
    _depth_stage(tmp_path), _policy_stage(tmp_path)
    profile = load_profile(str(_pipeline_profile(tmp_path)))
    other = tmp_path / "other-policy.onnx"
    other.write_bytes((tmp_path / "policy.onnx").read_bytes())
    pipeline = load_pipeline(profile, f"policy={other}")
    assert [(name, runner.path) for name, runner in pipeline.models] == [
        ("depth", tmp_path / "depth.onnx"),
        ("policy", other),
    ]
    with pytest.raises(ModelError, match=f"--model policy={tmp_path}/none.onnx: no such file"):
        load_pipeline(profile, f"policy={tmp_path}/none.onnx")
    with pytest.raises(ModelError, match="this pipeline's models are depth, policy"):
        load_pipeline(profile, f"path={other}")


def test_a_pipeline_drives_and_reports_a_budget_line_per_model(tmp_path):
    _depth_stage(tmp_path), _policy_stage(tmp_path)
    profile = _pipeline_profile(tmp_path)
    report = tmp_path / "r.json"
    args = ["--profile", str(profile), "--camera", "synthetic://", "--frames", "40", "--quiet"]
    result = subprocess.run(
        [NAVRUN, *args, "--report", str(report)], capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL
    )
    assert result.returncode == 0, result.stderr
    data = json.loads(report.read_text())
    stages = data["latency_ms"]["stages"]
    assert stages["infer.depth"]["p50"] > 0 and stages["infer.policy"]["p50"] > 0
    assert set(data["stage_overruns"]) >= {"infer.depth", "infer.policy"}
    assert [m["name"] for m in data["pipeline"]] == ["depth", "policy"]
    assert data["model"]["path"].endswith("policy.onnx")
