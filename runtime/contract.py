"""The model contract: what an ONNX file must carry so the runtime can use it correctly.

It is one JSON entry, under CONTRACT_KEY, in the model's metadata_props. It holds the architecture,
the input tensor, every preprocessing parameter, the class-to-steering table and provenance,
so that a wrong model fails at start instead of driving.
Standard library only: export writes it, runtime reads it.
"""

import json
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

from profiles.schema import DepthPreprocess, ImagePreprocess, VoxelPreprocess, speed_shares
from profiles.validate import build_dataclass, build_value
from runtime.errors import ContractError

CONTRACT_KEY = "navrun.contract"
# 2 added extra_inputs, 3 output.forward and output.lateral, 4 preprocess.standardise, 5
# preprocess.lens_radius_px; an older contract is read as one with none of them. A newer one is
# refused: a navrun that skipped a preprocessing step would drive on inputs its model never saw.
CONTRACT_VERSION = 5
READABLE_VERSIONS = (1, 2, 3, 4, CONTRACT_VERSION)

STEERING_CONVENTION = "ROS REP 103: positive is counter-clockwise (a left turn), degrees"


@dataclass(frozen=True)
class TensorSpec:
    name: str
    layout: str  # e.g. "NCHW"
    shape: tuple[int | str, ...]  # a str names a dynamic axis, e.g. "batch"
    dtype: str  # numpy dtype name, e.g. "float32"


@dataclass(frozen=True)
class TensorPreprocess:
    """The input is the output of the model before it in a pipeline, fed as it comes."""

    kind: Literal["tensor"]
    width: int
    height: int


Preprocess = ImagePreprocess | DepthPreprocess | VoxelPreprocess | TensorPreprocess


@dataclass(frozen=True)
class OutputSpec:
    name: str
    # logits: unnormalised class scores, softmax gives confidence; tensor: the next model's input
    meaning: Literal["logits", "tensor"]
    steering_deg: tuple[float, ...]  # class index -> steering value; empty for a tensor
    convention: str = STEERING_CONVENTION
    # class index -> share of the speed forwards, and sideways to the left; empty: all forwards at 1, none sideways
    forward: tuple[float, ...] = ()
    lateral: tuple[float, ...] = ()

    @property
    def speed_shares(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        return speed_shares(len(self.steering_deg), self.forward, self.lateral)


@dataclass(frozen=True)
class StateSpec:
    """A recurrent state tensor fed back from output to input on the next tick."""

    input: str
    output: str
    shape: tuple[int, ...]


@dataclass(frozen=True)
class ExtraInputSpec:
    """A model input beside the frame, which the runtime fills from its source (docs/models.md):
    previous_command, the one-hot filtered class of the tick before, all zeros when there is none;
    goal_image, a target view preprocessed as the frames are."""

    name: str
    source: Literal["previous_command", "goal_image"]
    shape: tuple[int | str, ...]
    dtype: str = "float32"


@dataclass(frozen=True)
class Provenance:
    trained: bool
    seed: int
    epochs: int
    dataset_sha256: str | None = None
    metrics: dict[str, Any] = field(default_factory=dict)
    created_utc: str = ""
    tools: dict[str, Any] = field(default_factory=dict)  # package versions used to make the file
    data: dict[str, Any] = field(default_factory=dict)  # what made the training set (its dataset.json)


@dataclass(frozen=True)
class ModelContract:
    arch: str
    arch_config: dict[str, Any]
    input: TensorSpec
    preprocess: Preprocess
    output: OutputSpec
    provenance: Provenance
    state: tuple[StateSpec, ...] = ()
    extra_inputs: tuple[ExtraInputSpec, ...] = ()
    version: int = CONTRACT_VERSION

    @property
    def classes(self) -> int:
        return len(self.output.steering_deg)

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str, source: str = "model contract") -> "ModelContract":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ContractError(f"{source}: not valid JSON: {exc}") from exc
        if isinstance(data, dict) and data.get("version") not in READABLE_VERSIONS:
            raise ContractError(
                f"{source}: contract version {data.get('version')!r} is not one this navrun reads "
                f"({', '.join(map(str, READABLE_VERSIONS))}); re-export the model, or update navrun"
            )
        contract = build_dataclass(cls, data, source, ContractError)
        contract.check()
        return contract

    def check(self) -> None:
        """Internal consistency; raises ContractError naming the first problem."""
        pre = self.preprocess
        problems = []
        if self.output.meaning == "logits" and not self.output.steering_deg:
            problems.append("output.steering_deg is empty")
        if any(len(shares) != self.classes for shares in self.output.speed_shares):
            problems.append("output.forward and output.lateral need one value per class, or none")
        if self.input.layout != "NCHW" or len(self.input.shape) != 4:
            problems.append(f"input must be NCHW with 4 dimensions, got {self.input.layout} {self.input.shape}")
        elif tuple(self.input.shape[2:]) != (pre.height, pre.width):
            problems.append(f"input shape {self.input.shape} does not match preprocess {pre.height}x{pre.width}")
        if isinstance(pre, ImagePreprocess):
            if self.input.shape[1] != pre.channels:
                problems.append(f"input shape {self.input.shape} does not have {pre.channels} channels for {pre.color}")
            elif not len(pre.mean) == len(pre.std) == self.input.shape[1]:
                problems.append("preprocess.mean and std need one value per input channel")
            if any(s <= 0 for s in pre.std):
                problems.append("preprocess.std must be positive")
            if pre.lens_radius_px and pre.lens_radius_px <= pre.mask_radius_px:
                problems.append("preprocess.lens_radius_px must be above mask_radius_px, or the input is all blanked")
        elif isinstance(pre, DepthPreprocess) and pre.clip_m <= 0:
            problems.append("preprocess.clip_m must be positive")
        elif isinstance(pre, VoxelPreprocess) and self.input.shape[1] != pre.bins:
            problems.append(f"input shape {self.input.shape} does not have preprocess.bins ({pre.bins}) channels")
        problems += self._extra_input_problems()
        if problems:
            raise ContractError(f"contract for {self.arch}: {problems[0]}")

    def _extra_input_problems(self) -> list[str]:
        problems = []
        names = [self.input.name, *(s.input for s in self.state), *(e.name for e in self.extra_inputs)]
        if len(set(names)) != len(names):
            problems.append(f"input names must differ, got {names}")
        for extra in self.extra_inputs:
            expected = {
                "previous_command": (self.input.shape[0], self.classes),
                "goal_image": tuple(self.input.shape),
            }[extra.source]
            if tuple(extra.shape) != expected or extra.dtype != "float32":
                problems.append(
                    f"extra input {extra.name!r} ({extra.source}) must be float32 {list(expected)}, "
                    f"got {extra.dtype} {list(extra.shape)}"
                )
        return problems


def preprocess_from_dict(data: dict[str, Any], source: str) -> Preprocess:
    return build_value(Preprocess, data, source, ContractError, "preprocess")


def read_contract(metadata: dict[str, str], source: str) -> ModelContract:
    """The contract from an ONNX model's metadata_props (as a dict), or a ContractError saying it is missing."""
    if CONTRACT_KEY not in metadata:
        raise ContractError(
            f"{source}: the model carries no navrun contract (metadata key {CONTRACT_KEY!r}); "
            "export it with 'navrun export'"
        )
    return ModelContract.from_json(metadata[CONTRACT_KEY], source)
