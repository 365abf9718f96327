"""Export a network to ONNX with its contract, and refuse to write one that disagrees with PyTorch."""

import contextlib
import io
import logging
import os
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import torch
from torch import nn

from export.contracts import INPUT_NAME
from export.models import channels_last
from runtime.contract import CONTRACT_KEY, ModelContract, read_contract

OPSET = 18
PARITY_SAMPLES = 1000
PARITY_TOLERANCE = 1e-4  # max |logit difference| between ONNX Runtime CPU and PyTorch eval


class ExportError(RuntimeError):
    """The exported model failed a check and was not written."""


@dataclass(frozen=True)
class ParityResult:
    samples: int
    max_abs_diff: float  # over every output: the logits or tensor, and any state
    argmax_agreement: float | None  # of the logits; None for a model that gives a tensor

    @property
    def ok(self) -> bool:
        return self.max_abs_diff <= PARITY_TOLERANCE and self.argmax_agreement in (None, 1.0)

    @property
    def agreement(self) -> str:
        return "n/a (a tensor output)" if self.argmax_agreement is None else f"{self.argmax_agreement:.2%}"


def example_inputs(
    contract: ModelContract, input_shape: tuple[int, ...], batch: int, generator: torch.Generator | None = None
) -> dict[str, torch.Tensor]:
    """Random inputs in the model's argument order: the frame, the recurrent state, then the
    contract's extra inputs. A previous command is one-hot, or none (zeros), as the runtime feeds
    it; a goal image is another frame."""
    inputs = {INPUT_NAME: torch.randn(batch, *input_shape, generator=generator)}
    for state in contract.state:
        inputs[state.input] = torch.randn(batch, *state.shape[1:], generator=generator)
    for extra in contract.extra_inputs:
        if extra.source == "goal_image":
            inputs[extra.name] = torch.randn(batch, *input_shape, generator=generator)
            continue
        classes = contract.classes
        index = torch.randint(-1, classes, (batch,), generator=generator)
        inputs[extra.name] = nn.functional.one_hot(index.clamp(min=0), classes).float() * (index >= 0)[:, None]
    return inputs


def to_onnx(model: nn.Module, input_shape: tuple[int, ...], contract: ModelContract) -> onnx.ModelProto:
    """Trace with the torch.export-based exporter; the batch axis stays dynamic, the contract is attached."""
    model.eval()
    # A batch of 2 keeps the exporter from specialising the batch axis to 1.
    example = example_inputs(contract, input_shape, 2)
    batch = torch.export.Dim("batch")
    with quiet_tools():
        program = torch.onnx.export(
            model,
            tuple(example.values()),
            dynamo=True,
            input_names=list(example),
            output_names=output_names(contract),
            dynamic_shapes=tuple({0: batch} for _ in example),
            opset_version=OPSET,
            verbose=False,
        )
    proto = program.model_proto
    set_contract(proto, contract)
    onnx.checker.check_model(proto, full_check=True)
    return proto


def output_names(contract: ModelContract) -> list[str]:
    """The model's outputs in its return order: the logits or tensor, then each state."""
    return [contract.output.name, *(state.output for state in contract.state)]


def set_contract(proto: onnx.ModelProto, contract: ModelContract) -> None:
    for entry in list(proto.metadata_props):
        if entry.key == CONTRACT_KEY:
            proto.metadata_props.remove(entry)
    proto.metadata_props.add(key=CONTRACT_KEY, value=contract.to_json())


def contract_of(proto: onnx.ModelProto, source: str) -> ModelContract:
    return read_contract({p.key: p.value for p in proto.metadata_props}, source)


def cpu_session(proto: onnx.ModelProto, threads: int = 0) -> ort.InferenceSession:
    """threads=0 lets ONNX Runtime choose; benchmarks pin 1, as on the robot."""
    options = ort.SessionOptions()
    options.log_severity_level = 3
    options.intra_op_num_threads = threads
    return ort.InferenceSession(proto.SerializeToString(), options, providers=["CPUExecutionProvider"])


def parity_check(
    model: nn.Module, proto: onnx.ModelProto, input_shape: tuple[int, ...], samples: int | None = None, seed: int = 0
) -> ParityResult:
    """ONNX Runtime CPU against PyTorch eval on `samples` random inputs (None: PARITY_SAMPLES)."""
    samples = PARITY_SAMPLES if samples is None else samples
    model.eval()
    session = cpu_session(proto)
    contract = contract_of(proto, "the exported model")
    generator = torch.Generator().manual_seed(seed)
    worst, agree = 0.0, 0
    for start in range(0, samples, 100):
        batch = example_inputs(contract, input_shape, min(100, samples - start), generator)
        with torch.no_grad():
            expected = model(*(channels_last(tensor) for tensor in batch.values()))
        expected = [t.numpy() for t in (expected if isinstance(expected, tuple) else (expected,))]
        got = session.run(output_names(contract), {name: tensor.numpy() for name, tensor in batch.items()})
        worst = max([worst, *(float(np.max(np.abs(g - e))) for g, e in zip(got, expected, strict=True))])
        agree += int(np.sum(got[0].argmax(1) == expected[0].argmax(1)))
    logits = contract.output.meaning == "logits"
    return ParityResult(samples, worst, agree / samples if logits else None)


def export_checked(
    model: nn.Module, input_shape: tuple[int, ...], contract: ModelContract, out: Path
) -> tuple[onnx.ModelProto, ParityResult]:
    """Export, check parity, then write atomically; nothing is written if a check fails."""
    proto = to_onnx(model, input_shape, contract)
    parity = parity_check(model, proto, input_shape)
    if not parity.ok:
        raise ExportError(
            f"parity check failed: max |output diff| {parity.max_abs_diff:.2e} (limit {PARITY_TOLERANCE:.0e}), "
            f"argmax agreement {parity.agreement}; {out} not written"
        )
    save_atomically(proto, out)
    return proto, parity


def save_atomically(proto: onnx.ModelProto, out: Path) -> None:
    tmp = out.with_name(f".{out.name}.tmp")
    onnx.save(proto, tmp)
    os.replace(tmp, out)


@contextlib.contextmanager
def quiet_tools() -> Iterator[None]:
    """The exporter, its optimiser and the quantizer narrate every step and warn about optional
    packages; keep the CLI's output ours. Errors still get through."""
    logging.disable(logging.WARNING)
    try:
        with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
            warnings.simplefilter("ignore")
            yield
    finally:
        logging.disable(logging.NOTSET)
