import onnx
import pytest

from export.data import read_dataset, split_by_sequence
from export.onnx_export import contract_of
from export.quantize import QuantizationRefused, make_variant


@pytest.fixture
def halves(fisheye_dataset):
    return split_by_sequence(read_dataset(fisheye_dataset), 0.5, seed=1)


@pytest.mark.parametrize("kind", ["int8", "fp16"])
def test_variant_agrees_with_fp32_and_reports_the_delta(trained_model1, halves, tmp_path, kind):
    result, _ = trained_model1
    calibration, holdout = halves
    out = tmp_path / f"m.{kind}.onnx"
    report = make_variant(result.onnx_path, out, kind, holdout, calibration, timing_runs=20)
    assert report.argmax_agreement >= 0.99 and report.frames == len(holdout)
    assert report.fp32_ms_p50 > 0 and report.variant_ms_p50 > 0
    contract = contract_of(onnx.load(out), str(out))
    assert contract.provenance.metrics["variant"] == kind
    if kind == "int8":
        assert any(n.op_type == "QuantizeLinear" for n in onnx.load(out).graph.node)


def test_a_variant_below_the_agreement_floor_is_not_written(trained_model1, halves, tmp_path, monkeypatch):
    monkeypatch.setattr("export.quantize.MIN_AGREEMENT", 1.01)  # no variant can reach it
    result, _ = trained_model1
    calibration, holdout = halves
    out = tmp_path / "m.int8.onnx"
    with pytest.raises(QuantizationRefused, match="not written"):
        make_variant(result.onnx_path, out, "int8", holdout, calibration, timing_runs=5)
    assert not out.exists()
