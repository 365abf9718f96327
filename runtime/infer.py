"""ModelRunner: an ONNX Runtime session with the profile's providers, its contract, and warm-up."""

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from profiles.schema import ImagePreprocess, Profile
from profiles.schema import Model as ModelConfig
from runtime.contract import ModelContract, OutputSpec, Provenance, TensorPreprocess, TensorSpec, read_contract
from runtime.errors import ContractError, ModelError
from runtime.onnxruntime_log import SEVERITY, onnxruntime, routed_native_log

log = logging.getLogger("navrun.infer")


@dataclass(frozen=True)
class Decision:
    class_index: int
    confidence: float
    finite: bool


def model_path(profile: Profile) -> Path:
    """The profile's model.path, a relative one taken from the profile's folder."""
    path = Path(profile.model.path)
    return path if path.is_absolute() else Path(profile.source).parent / path


def _provider_options(name: str, config: ModelConfig) -> dict[str, str]:
    if name == "TensorrtExecutionProvider":
        return {
            "trt_fp16_enable": str(config.trt_fp16),
            "trt_engine_cache_enable": "True",
            "trt_engine_cache_path": config.trt_engine_cache,
        }
    return {}


class ModelRunner:
    """One model. In a pipeline only the first takes frames and only the last gives the logits."""

    def __init__(self, path: Path, profile: Profile, *, takes_frames: bool = True, gives_logits: bool = True) -> None:
        if not path.is_file():
            raise ModelError(f"model {path} does not exist")
        config = profile.model
        ort = onnxruntime()
        available = ort.get_available_providers()
        wanted = [p for p in config.providers if p in available]
        if not wanted:
            raise ModelError(f"none of the providers {list(config.providers)} is in this onnxruntime ({available})")
        options = ort.SessionOptions()
        options.intra_op_num_threads = config.intra_op_threads
        options.inter_op_num_threads = 1
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        # A spinning worker thread would steal the CPU the control loop runs on.
        options.add_session_config_entry("session.intra_op.allow_spinning", "1" if config.intra_op_spinning else "0")
        options.log_severity_level = SEVERITY[config.log_level]
        try:
            with routed_native_log():
                self.session = ort.InferenceSession(
                    str(path), options, providers=[(p, _provider_options(p, config)) for p in wanted]
                )
        except Exception as exc:  # onnxruntime raises its own untyped errors for bad files
            raise ModelError(f"model {path} cannot be loaded: {exc}") from exc
        self.path = path
        self.providers = self.session.get_providers()
        self.fallback = [p for p in config.providers if p not in self.providers]
        if self.fallback:
            log.warning(
                "provider fallback for %s: asked for %s, running on %s (%s not available here)",
                path.name,
                ", ".join(config.providers),
                ", ".join(self.providers),
                ", ".join(self.fallback),
            )
        metadata = self.session.get_modelmeta().custom_metadata_map
        self.contract = self._contract(metadata, profile, path)
        check_contract(self.contract, profile, str(path), takes_frames, gives_logits)
        self.gives_logits = gives_logits
        self._input = self.contract.input.name
        self._output = self.contract.output.name
        self._feed: dict[str, np.ndarray] = {}
        self._state = {s.input: np.zeros(s.shape, np.float32) for s in self.contract.state}
        # Where each state output sits among the session's outputs, looked up once, not per tick.
        names = [o.name for o in self.session.get_outputs()]
        missing = [s.output for s in self.contract.state if s.output not in names]
        if missing:
            raise ContractError(f"{path}: the contract names state outputs {missing} that the model does not have")
        self._state_outputs = [(s.input, names.index(s.output)) for s in self.contract.state]
        self._check_inputs(path)
        # Extra inputs live in fixed buffers the feed holds, updated in place.
        self._extras = {e.name: np.zeros(_static(e.shape), np.float32) for e in self.contract.extra_inputs}
        self._previous = [self._extras[e.name] for e in self.contract.extra_inputs if e.source == "previous_command"]
        self._goals = [self._extras[e.name] for e in self.contract.extra_inputs if e.source == "goal_image"]
        self._goal_set = False
        width = self.session.get_outputs()[0].shape[-1]
        if isinstance(width, int) and gives_logits:  # a symbolic width is checked on a warm-up run instead
            self._check_output_width(width, profile)
        self._profile = profile

    @staticmethod
    def _contract(metadata: dict[str, str], profile: Profile, path: Path) -> ModelContract:
        try:
            return read_contract(metadata, str(path))
        except ContractError:
            if not profile.model.contract_from_profile:
                raise
        # An explicit override: the profile says how to feed this contract-less model.
        pre = profile.preprocess
        channels = pre.channels if isinstance(pre, ImagePreprocess) else 1
        return ModelContract(
            arch="unknown",
            arch_config={},
            input=TensorSpec("input", "NCHW", ("batch", channels, pre.height, pre.width), "float32"),
            preprocess=pre,
            output=OutputSpec(
                "logits",
                "logits",
                profile.steering.classes_deg,
                forward=profile.steering.classes_forward,
                lateral=profile.steering.classes_lateral,
            ),
            provenance=Provenance(trained=False, seed=0, epochs=0),
        )

    def run(self, tensor: np.ndarray) -> np.ndarray:
        """Logits for one preprocessed frame; recurrent state, if any, carries over to the next call.

        A state that comes out non-finite would be fed back for ever, whatever the frames. So it is
        never kept: the state starts again from zero, and this call's logits are NaN, which the
        loop treats as any non-finite output (a safe stop), even where the logits themselves were
        finite."""
        feed = self._feed
        feed[self._input] = tensor
        feed.update(self._state)
        feed.update(self._extras)
        outputs = self.session.run(None, feed)
        for _, index in self._state_outputs:
            if not np.isfinite(outputs[index]).all():
                self.reset_state()
                return np.full_like(outputs[0], np.nan)
        for name, index in self._state_outputs:
            self._state[name] = outputs[index]
        return outputs[0]

    def reset_state(self) -> None:
        """Recurrent state and the previous command start again: zeros, which mean 'none'."""
        for name in self._state:
            self._state[name][...] = 0.0
        for previous in self._previous:
            previous[...] = 0.0

    def feed_back(self, class_index: int) -> None:
        """The tick's filtered class, which a previous_command input sees on the next run."""
        for previous in self._previous:
            previous[...] = 0.0
            previous[0, class_index] = 1.0

    @property
    def needs_goal(self) -> bool:
        return bool(self._goals)

    def set_goal(self, tensor: np.ndarray) -> None:
        """The target view, preprocessed as a frame is; the model sees it from the next run on."""
        for goal in self._goals:
            if tensor.shape != goal.shape:
                raise ModelError(f"{self.path}: a goal image must preprocess to {goal.shape}, got {tensor.shape}")
            goal[...] = tensor
        self._goal_set = True

    def warm_up(self, tensor: np.ndarray, runs: int) -> None:
        """At least one run, which also checks the output width the model really gives."""
        if self.needs_goal and not self._goal_set:
            raise ModelError(f"{self.path} steers towards a goal image and none is set: give one with model.goal_image")
        for _ in range(max(1, runs)):
            output = self.run(tensor)
        if self.gives_logits:
            self._check_output_width(output.shape[-1], self._profile)
        self.reset_state()

    @property
    def output_shape(self) -> tuple[int | str, ...]:
        """What the model gives, as the session declares it: a str is a dynamic axis."""
        return tuple(self.session.get_outputs()[0].shape)

    def _check_inputs(self, path: Path) -> None:
        """Every input the session has is one the contract feeds, and the reverse."""
        fed = {self.contract.input.name, *(s.input for s in self.contract.state)}
        fed |= {e.name for e in self.contract.extra_inputs}
        present = {i.name for i in self.session.get_inputs()}
        if present - fed:
            raise ContractError(f"{path}: model inputs {sorted(present - fed)} are not in its contract")
        if fed - present:
            raise ContractError(f"{path}: the contract feeds inputs {sorted(fed - present)} the model does not have")

    def _check_output_width(self, width: int, profile: Profile) -> None:
        classes = len(profile.steering.classes_deg)
        if width != classes:
            raise ContractError(
                f"{self.path} gives {width} class scores, but profile {profile.name} steers with "
                f"{classes} (steering.classes_deg)"
            )


def _static(shape: tuple[int | str, ...]) -> tuple[int, ...]:
    """A declared shape with its dynamic (named) axes, the batch, at 1."""
    return tuple(d if isinstance(d, int) else 1 for d in shape)


def decode(logits: np.ndarray) -> Decision:
    """Argmax and softmax confidence; a non-finite output is flagged, never turned into a class.

    In plain Python: on a handful of scores, right after inference and a sleep, numpy's calls
    took 60 us p50 and this 28 us (on the 2-core development VM)."""
    row = logits[0].tolist()
    if not all(map(math.isfinite, row)):
        return Decision(-1, 0.0, False)
    index = max(range(len(row)), key=row.__getitem__)  # the first of equal maxima, as argmax
    top = row[index]
    return Decision(index, 1.0 / sum(math.exp(score - top) for score in row), True)


def check_contract(
    contract: ModelContract, profile: Profile, source: str, takes_frames: bool = True, gives_logits: bool = True
) -> None:
    """A model and a profile that do not match give one clear error at start. In a pipeline a model
    fed by another must take a tensor, and one that feeds another must give one."""
    actual = contract.preprocess
    expected = profile.preprocess if takes_frames else TensorPreprocess("tensor", actual.width, actual.height)
    if type(expected) is not type(actual):
        feeder = f"profile {profile.name} gives" if takes_frames else "the model before it in the pipeline gives"
        raise ContractError(f"{source}: the model takes {actual.kind} input, {feeder} {expected.kind}")
    if contract.output.meaning != ("logits" if gives_logits else "tensor"):
        role = "steers" if gives_logits else "feeds the next model"
        raise ContractError(f"{source}: the model gives {contract.output.meaning}, and it {role} in this profile")
    from_model = {"mean", "std"}  # measured on the training set: the model's to say
    mismatched = [
        f"preprocess.{key}: profile {value!r}, model {getattr(actual, key)!r}"
        for key, value in expected.__dict__.items()
        if key not in from_model and getattr(actual, key) != value
    ]
    if gives_logits:
        output = contract.output
        keys = ("classes_deg", "classes_forward", "classes_lateral")
        theirs = (output.steering_deg, *output.speed_shares)
        mine = (profile.steering.classes_deg, *profile.steering.speed_shares)
        mismatched += [
            f"steering.{key}: profile {list(a)}, model {list(b)}"
            for key, a, b in zip(keys, mine, theirs, strict=True)
            # speeds are compared class by class, once the classes are the same in number
            if tuple(a) != tuple(b) and (key == keys[0] or len(mine[0]) == len(theirs[0]))
        ]
    if mismatched:
        raise ContractError(f"{source} does not fit profile {profile.name}: " + "; ".join(mismatched))
