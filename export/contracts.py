"""The model contract each architecture is exported with: its input, preprocessing and steering table."""

import datetime
import importlib.metadata
from dataclasses import asdict, replace
from typing import Any

from export.event_models import EventDepthConfig, PathConfig
from export.goal_models import GoalConfig
from export.models import Config, MazeConfig, SphericalConfig, input_shape, takes_previous_command
from profiles import Profile
from profiles.schema import Standardise
from runtime.contract import (
    DepthPreprocess,
    ExtraInputSpec,
    ImagePreprocess,
    ModelContract,
    OutputSpec,
    Provenance,
    StateSpec,
    TensorPreprocess,
    TensorSpec,
    VoxelPreprocess,
)

INPUT_NAME = "input"
OUTPUT_NAME = "logits"
PREVIOUS_NAME = "previous_command"
DEPTH_NAME = "depth"  # the event pipeline's stage 1 output, stage 2's input
GOAL_NAME = "goal_image"  # the goal profile's target view, beside the current one
PATH_STATE = ("hidden", "cell")  # the LSTM's state, in PathNet's argument order: hidden_in, cell_in
DEPTH_CLIP_M = 15.0  # "Self-Balancing Steering" truncates depth at 15 m
SCOOTER_STEP_DEG = 1.0  # handlebar classes 1 degree apart
SPHERICAL_MAX_DEG = 90.0  # Y_K = 90 degrees in "Uncalibrated Spherical Images"
MAZE_TURN_DEG = 45.0  # left and right: a heading offset the maze profile's plant turns at 90 deg/s


def sky_mask_radius(size: int) -> int:
    """The public code of "Uncalibrated Spherical Images" zeroes a disc of radius floor(size/2)/2."""
    return (size // 2) // 2


def steering_table(config: Config) -> tuple[float, ...]:
    """Class index -> steering in degrees, ascending, so index 0 is the hardest right turn (REP 103)."""
    if isinstance(config, SphericalConfig):
        step = SPHERICAL_MAX_DEG / config.k
        return tuple(step * i for i in range(-config.k, config.k + 1))
    half = (config.classes - 1) / 2
    step = MAZE_TURN_DEG / half if isinstance(config, MazeConfig) else SCOOTER_STEP_DEG
    return tuple(step * (i - half) for i in range(config.classes))


def default_preprocess(
    config: Config,
    mean: tuple[float, ...] = (0.0, 0.0, 0.0),
    std: tuple[float, ...] = (1.0, 1.0, 1.0),
    standardise: Standardise = "dataset",
    mask_radius_px: int | None = None,
    lens_radius_px: int | None = None,
) -> ImagePreprocess | DepthPreprocess:
    """The contract's preprocessing for config's input. mask_radius_px: the sky disc of a fisheye
    input, in pixels of the network's input; None: sky_mask_radius's. lens_radius_px: the circle
    its image fills; None: the whole square."""
    if isinstance(config, SphericalConfig):
        size = config.input_size
        mask = sky_mask_radius(size) if mask_radius_px is None else mask_radius_px
        lens = lens_radius_px or 0
        if not 0 <= mask <= size // 2:
            raise ValueError(f"the sky mask's radius must be from 0 to {size // 2} px, got {mask}")
        if lens and not mask < lens <= size // 2:
            raise ValueError(
                f"the lens circle's radius must be above the sky mask's ({mask}) and at most {size // 2} px, got {lens}"
            )
        return ImagePreprocess(
            kind="image",
            width=size,
            height=size,
            interpolation="area",
            color="yuv",
            mask_radius_px=mask,
            mean=mean,
            std=std,
            standardise=standardise,
            lens_radius_px=lens,
        )
    if mask_radius_px is not None or lens_radius_px is not None:
        raise ValueError("only a fisheye input has a sky disc to mask and a lens circle")
    if isinstance(config, MazeConfig):
        return ImagePreprocess(
            "image", config.input_width, config.input_height, "area", "bgr", 0, mean, std, standardise=standardise
        )
    if standardise != "dataset":
        raise ValueError(f"a depth input has no colour to standardise per frame; {standardise!r} is for images")
    return DepthPreprocess("depth", config.input_width, config.input_height, "nearest", DEPTH_CLIP_M)


def tool_versions() -> dict[str, str]:
    versions = {}
    for package in ("navrun", "torch", "onnx", "onnxruntime"):
        try:
            versions[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            versions[package] = "unknown"
    return versions


def make_contract(
    arch: str,
    config: Config,
    preprocess: ImagePreprocess | DepthPreprocess,
    *,
    trained: bool,
    seed: int,
    epochs: int,
    dataset_sha256: str | None = None,
    metrics: dict[str, Any] | None = None,
    data: dict[str, Any] | None = None,
) -> ModelContract:
    channels, height, width = input_shape(config)
    return _checked(
        ModelContract(
            arch=arch,
            arch_config=_config_dict(config),
            input=TensorSpec(INPUT_NAME, "NCHW", ("batch", channels, height, width), "float32"),
            preprocess=preprocess,
            output=OutputSpec(OUTPUT_NAME, "logits", steering_table(config)),
            provenance=provenance(trained, seed, epochs, dataset_sha256, metrics, data),
            extra_inputs=extra_inputs(config),
        )
    )


def depth_contract(config: EventDepthConfig, provenance: Provenance) -> ModelContract:
    """Stage 1 of the event pipeline: a voxel grid in, depth over the clip distance out, as a tensor."""
    h, w = config.input_height, config.input_width
    return _checked(
        ModelContract(
            arch="event_depth",
            arch_config=_config_dict(config),
            input=TensorSpec(INPUT_NAME, "NCHW", ("batch", config.bins, h, w), "float32"),
            preprocess=VoxelPreprocess("voxel", w, h, "area", config.bins),
            output=OutputSpec(DEPTH_NAME, "tensor", ()),
            provenance=provenance,
        )
    )


def path_contract(config: PathConfig, provenance: Provenance) -> ModelContract:
    """Stage 2: the depth before it in, left / forward / right out, the LSTM's state carried by the runtime."""
    h, w = config.input_height, config.input_width
    return _checked(
        ModelContract(
            arch="event_path",
            arch_config=_config_dict(config),
            input=TensorSpec(INPUT_NAME, "NCHW", ("batch", 1, h, w), "float32"),
            preprocess=TensorPreprocess("tensor", w, h),
            output=OutputSpec(
                OUTPUT_NAME, "logits", steering_table(MazeConfig(classes=config.classes))
            ),  # the maze's plant
            provenance=provenance,
            state=tuple(StateSpec(f"{name}_in", f"{name}_out", (1, config.hidden)) for name in PATH_STATE),
        )
    )


def goal_contract(config: GoalConfig, profile: Profile, mean: float, std: float, made: Provenance) -> ModelContract:
    """The goal network: the grey view preprocessed as the profile does it (its training pairs went
    through that preprocessing), with the pairs' mean and std, and the target view alike, to the
    profile's moves, which the contract carries with their speeds."""
    shape = ("batch", 1, config.size, config.size)
    steering = profile.steering
    if not isinstance(profile.preprocess, ImagePreprocess):
        raise ValueError(f"profile {profile.name} does not preprocess images")
    return _checked(
        ModelContract(
            arch="goal",
            arch_config=_config_dict(config),
            input=TensorSpec(INPUT_NAME, "NCHW", shape, "float32"),
            preprocess=replace(profile.preprocess, mean=(mean,), std=(std,)),
            output=OutputSpec(
                OUTPUT_NAME,
                "logits",
                steering.classes_deg,
                forward=steering.classes_forward,
                lateral=steering.classes_lateral,
            ),
            provenance=made,
            extra_inputs=(ExtraInputSpec(GOAL_NAME, "goal_image", shape),),
        )
    )


def provenance(
    trained: bool,
    seed: int,
    epochs: int,
    dataset_sha256: str | None = None,
    metrics: dict[str, Any] | None = None,
    data: dict[str, Any] | None = None,
) -> Provenance:
    return Provenance(
        trained=trained,
        seed=seed,
        epochs=epochs,
        dataset_sha256=dataset_sha256,
        metrics=metrics or {},
        created_utc=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        tools=tool_versions(),
        data=data or {},
    )


def extra_inputs(config: Config) -> tuple[ExtraInputSpec, ...]:
    if takes_previous_command(config):
        return (ExtraInputSpec(PREVIOUS_NAME, "previous_command", ("batch", config.classes)),)
    return ()


def _config_dict(config: Config | EventDepthConfig | PathConfig | GoalConfig) -> dict[str, Any]:
    return {"type": type(config).__name__, **asdict(config)}


def _checked(contract: ModelContract) -> ModelContract:
    """Every contract a model is exported with has passed the checks the runtime loads it with."""
    contract.check()
    return contract
