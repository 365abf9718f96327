"""INT8 (static, QDQ) and FP16 variants of an exported model, accepted only if they agree with FP32.

Each is compared with the FP32 model on a held-out dataset. The variant is refused unless its argmax
agrees with FP32's on at least 99% of frames. The accuracy delta is reported, and so is the speed
of both, measured side by side on this CPU, since INT8 is often no faster for small CNNs.
"""

import json
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import onnx
from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quantize_static
from onnxruntime.quantization.shape_inference import quant_pre_process
from onnxruntime.transformers.float16 import convert_float_to_float16

from export.contracts import INPUT_NAME, OUTPUT_NAME
from export.data import Sample
from export.onnx_export import contract_of, cpu_session, quiet_tools, save_atomically, set_contract
from export.train import preprocess_all

MIN_AGREEMENT = 0.99


class QuantizationRefused(RuntimeError):
    """The variant disagreed with FP32 too often and was not written."""


@dataclass(frozen=True)
class VariantReport:
    kind: str
    frames: int
    argmax_agreement: float
    accuracy_fp32: float
    accuracy_variant: float
    fp32_ms_p50: float
    variant_ms_p50: float
    fp32_ms_p99: float
    variant_ms_p99: float

    @property
    def accuracy_delta(self) -> float:
        return self.accuracy_variant - self.accuracy_fp32

    @property
    def speedup(self) -> float:
        return self.fp32_ms_p50 / self.variant_ms_p50

    def summary(self) -> str:
        return (
            f"{self.kind}: argmax agreement with FP32 {self.argmax_agreement:.2%} on {self.frames} held-out frames, "
            f"accuracy {self.accuracy_fp32:.2%} -> {self.accuracy_variant:.2%} ({self.accuracy_delta:+.2%}); "
            f"latency p50 {self.fp32_ms_p50:.3f} -> {self.variant_ms_p50:.3f} ms ({self.speedup:.2f}x), "
            f"p99 {self.fp32_ms_p99:.3f} -> {self.variant_ms_p99:.3f} ms, batch 1, 1 thread, CPU"
        )


class _Calibration(CalibrationDataReader):
    def __init__(self, tensors: np.ndarray) -> None:
        self._items: Iterator[dict[str, np.ndarray]] = iter({INPUT_NAME: t[None]} for t in tensors)

    def get_next(self) -> dict[str, np.ndarray] | None:
        return next(self._items, None)


def _predict(proto: onnx.ModelProto, tensors: np.ndarray) -> np.ndarray:
    session = cpu_session(proto)
    return np.concatenate(
        [session.run([OUTPUT_NAME], {INPUT_NAME: tensors[i : i + 64]})[0].argmax(1) for i in range(0, len(tensors), 64)]
    )


def _latency_ms(fp32: onnx.ModelProto, variant: onnx.ModelProto, sample: np.ndarray, runs: int) -> tuple[float, ...]:
    """Interleaved runs of both models, so machine noise hits them alike: (fp32 p50, variant p50, p99s)."""
    sessions = [cpu_session(fp32, threads=1), cpu_session(variant, threads=1)]
    feed = {INPUT_NAME: sample[None]}
    times: list[list[float]] = [[], []]
    for _ in range(20):
        for session in sessions:
            session.run([OUTPUT_NAME], feed)
    for _ in range(runs):
        for index, session in enumerate(sessions):
            start = time.perf_counter()
            session.run([OUTPUT_NAME], feed)
            times[index].append((time.perf_counter() - start) * 1e3)
    p50 = [float(np.percentile(t, 50)) for t in times]
    p99 = [float(np.percentile(t, 99)) for t in times]
    return p50[0], p50[1], p99[0], p99[1]


def make_variant(
    fp32_path: Path,
    out: Path,
    kind: str,
    holdout: list[Sample],
    calibration: list[Sample] | None = None,
    timing_runs: int = 300,
) -> VariantReport:
    """Write the INT8 or FP16 variant of fp32_path to out, or raise QuantizationRefused."""
    fp32 = onnx.load(fp32_path)
    contract = contract_of(fp32, str(fp32_path))
    held_out = preprocess_all(holdout, contract.preprocess)
    labels = np.array([s.label for s in holdout])
    if kind == "int8":
        if not calibration:
            raise ValueError("INT8 needs calibration frames")
        variant = _int8(fp32_path, out, preprocess_all(calibration, contract.preprocess))
    elif kind == "fp16":
        # Inputs and outputs stay float32, so the runtime feeds the model the same way.
        variant = convert_float_to_float16(fp32, keep_io_types=True)
    else:
        raise ValueError(f"unknown variant {kind!r}")
    expected, got = _predict(fp32, held_out), _predict(variant, held_out)
    timing = _latency_ms(fp32, variant, held_out[0], timing_runs)
    report = VariantReport(
        kind,
        len(labels),
        float(np.mean(expected == got)),
        float(np.mean(expected == labels)),
        float(np.mean(got == labels)),
        *timing[:2],
        *timing[2:],
    )
    if report.argmax_agreement < MIN_AGREEMENT:
        raise QuantizationRefused(
            f"{kind} agrees with FP32 on only {report.argmax_agreement:.2%} of held-out frames "
            f"(minimum {MIN_AGREEMENT:.0%}); {out} not written"
        )
    metrics = {
        **contract.provenance.metrics,
        "variant": kind,
        "variant_report": json.loads(json.dumps(report.__dict__)),
    }
    set_contract(variant, replace(contract, provenance=replace(contract.provenance, metrics=metrics)))
    save_atomically(variant, out)
    return report


def _int8(fp32_path: Path, out: Path, calibration: np.ndarray) -> onnx.ModelProto:
    prepared = out.with_name(f".{out.stem}.prepared.onnx")
    staged = out.with_name(f".{out.stem}.int8.onnx")
    try:
        with quiet_tools():
            quant_pre_process(str(fp32_path), str(prepared), skip_symbolic_shape=True)
            quantize_static(
                str(prepared),
                str(staged),
                _Calibration(calibration),
                quant_format=QuantFormat.QDQ,
                per_channel=True,
                activation_type=QuantType.QUInt8,
                weight_type=QuantType.QInt8,
            )
        return onnx.load(staged)
    finally:
        prepared.unlink(missing_ok=True)
        staged.unlink(missing_ok=True)
