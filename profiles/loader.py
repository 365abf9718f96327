"""Load a platform profile from TOML into frozen dataclasses. Standard library only.

Layers, later ones winning key by key:
1. the profile itself (a bundled name such as spherical, or a path to a .toml);
2. /etc/navrun/<name>.toml, if it exists (the robot's own settings);
3. each --config FILE, in the order given;
4. each --set key=value, in the order given (value in TOML syntax; a bare word is a string).

Every problem is reported as one ProfileError line naming the file, the key and what is wrong.
"""

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from profiles import toml
from profiles.schema import CHROMA_STANDARDISE, ImagePreprocess, Profile, VoxelPreprocess
from profiles.validate import build_dataclass

PROFILE_DIR = Path(__file__).resolve().parent
SYSTEM_DIR = Path("/etc/navrun")
MAX_TTL_MS = 200  # the wire protocol's cap on one DRIVE's lifetime


class ProfileError(ValueError):
    """A profile that does not exist or does not validate."""


def available_profiles() -> list[str]:
    return sorted(path.stem for path in PROFILE_DIR.glob("*.toml"))


def profile_path(name_or_path: str) -> Path:
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml":
        if not candidate.is_file():
            raise ProfileError(f"{candidate}: no such profile file")
        return candidate
    path = PROFILE_DIR / f"{name_or_path}.toml"
    if not path.is_file():
        names = ", ".join(available_profiles())
        raise ProfileError(f"unknown profile {name_or_path!r}; available profiles: {names}")
    return path


def load_profile(
    name_or_path: str,
    configs: Sequence[Path] = (),
    sets: Sequence[str] = (),
    system_dir: Path | None = SYSTEM_DIR,
) -> Profile:
    """The profile with its override layers applied, validated."""
    path = profile_path(name_or_path)
    data = _read_toml(path)
    layers = [str(path)]
    system = None if system_dir is None else system_dir / f"{path.stem}.toml"
    for extra in ([system] if system is not None and system.is_file() else []) + list(configs):
        if not extra.is_file():
            raise ProfileError(f"{extra}: no such config file")
        _merge(data, _read_toml(extra))
        layers.append(str(extra))
    for assignment in sets:
        _merge(data, _parse_set(assignment))
    if sets:
        # Quoted when it holds a newline or another control character: an error stays one line.
        layers.append("--set " + " ".join(a if a.isprintable() else repr(a) for a in sets))
    source = " + ".join(layers)
    data.pop("source", None)
    profile = build_dataclass(Profile, data, source, ProfileError)
    profile = dataclasses.replace(profile, source=str(path))
    _check_semantics(profile, source)
    return profile


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        return toml.loads(path.read_text(encoding="utf-8"))
    except toml.TOMLDecodeError as exc:
        raise ProfileError(f"{path}: not valid TOML: {exc}") from exc


def _merge(base: dict[str, Any], layer: dict[str, Any]) -> None:
    for key, value in layer.items():
        if isinstance(value, dict) and isinstance(base.get(key), dict):
            _merge(base[key], value)
        else:
            base[key] = value


def _parse_set(assignment: str) -> dict[str, Any]:
    key, sep, text = assignment.partition("=")
    key = key.strip()
    if not sep or not key or any(not part for part in key.split(".")):
        raise ProfileError(f"--set {assignment!r}: expected key=value, e.g. actuation.speed_mps=0.3")
    try:
        value = toml.loads(f"v = {text.strip()}")["v"]
    except toml.TOMLDecodeError:
        value = text.strip()  # a bare word, e.g. link.url=/dev/ttyUSB0
    nested: dict[str, Any] = {}
    cursor = nested
    *parents, leaf = key.split(".")
    for part in parents:
        cursor = cursor.setdefault(part, {})
    cursor[leaf] = value
    return nested


def _check_semantics(profile: Profile, source: str) -> None:
    period_ms = 1000.0 / profile.rate_hz if profile.rate_hz > 0 else float("inf")
    problem = next((p for p in _problems(profile, period_ms) if p), None)
    if problem:
        raise ProfileError(f"{source}: {problem}")


def _problems(profile: Profile, period_ms: float) -> list[str | None]:
    act, budget, deadline = profile.actuation, profile.budget, profile.deadline
    stages = {
        "capture_ms": budget.capture_ms,
        "preprocess_ms": budget.preprocess_ms,
        "infer_ms": budget.infer_ms,
        "filter_ms": budget.filter_ms,
        "actuate_ms": budget.actuate_ms,
    }
    camera, preprocess = profile.camera, profile.preprocess
    wide = [v for v in profile.steering.classes_deg if abs(v) > act.max_steer_deg]
    return [
        f"rate_hz must be positive, got {profile.rate_hz}" if profile.rate_hz <= 0 else None,
        f"actuation.ttl_ms must be in 1..{MAX_TTL_MS} (protocol cap), got {act.ttl_ms}"
        if not 0 < act.ttl_ms <= MAX_TTL_MS
        else None,
        f"actuation.ttl_ms ({act.ttl_ms}) must exceed one period ({period_ms:.1f} ms) "
        "or every command expires before the next"
        if 0 < act.ttl_ms <= period_ms
        else None,
        "steering.classes_deg must not be empty" if not profile.steering.classes_deg else None,
        f"steering.classes_deg {wide} exceed actuation.max_steer_deg ({act.max_steer_deg})" if wide else None,
        *_speed_share_problems(profile),
        f"actuation.speed_mps must be in 0..max_speed_mps ({act.max_speed_mps})"
        if not 0 <= act.speed_mps <= act.max_speed_mps
        else None,
        "actuation.max_steer_rate_dps must be positive" if act.max_steer_rate_dps <= 0 else None,
        "link.telemetry_timeout_ms and link.write_timeout_ms must be positive"
        if profile.link.telemetry_timeout_ms <= 0 or profile.link.write_timeout_ms <= 0
        else None,
        f"budget.total_ms ({budget.total_ms}) exceeds the period ({period_ms:.2f} ms at {profile.rate_hz:g} Hz)"
        if budget.total_ms > period_ms
        else None,
        next((f"budget.{k} must be positive, got {v}" for k, v in stages.items() if v <= 0), None),
        next(
            (
                f"budget.{k} ({v}) exceeds budget.total_ms ({budget.total_ms})"
                for k, v in stages.items()
                if v > budget.total_ms
            ),
            None,
        ),
        f"filter.window must be odd and at least 1, got {profile.filter.window}"
        if profile.filter.window < 1 or profile.filter.window % 2 == 0
        else None,
        "deadline.max_frame_age_ms must be positive" if deadline.max_frame_age_ms <= 0 else None,
        "deadline.miss_limit and deadline.recover_ticks must be at least 1"
        if deadline.miss_limit < 1 or deadline.recover_ticks < 1
        else None,
        "deadline.max_rearms must be at least 0 and deadline.rearm_window_s positive"
        if deadline.max_rearms < 0 or deadline.rearm_window_s <= 0
        else None,
        f"preprocess.kind {preprocess.kind!r} does not fit camera.format {camera.format!r}"
        if camera.frame_format.preprocess != preprocess.kind
        else None,
        f"preprocess.standardise {preprocess.standardise!r} needs preprocess.color 'yuv', got {preprocess.color!r}"
        if isinstance(preprocess, ImagePreprocess)
        and preprocess.standardise in CHROMA_STANDARDISE
        and preprocess.color != "yuv"
        else None,
        "camera.fps, camera.width and camera.height must be positive"
        if min(camera.fps, camera.width, camera.height) <= 0
        else None,
        "camera.event_bins must be at least 2 and camera.event_window_ms positive"
        if camera.event_bins < 2 or camera.event_window_ms <= 0
        else None,
        f"preprocess.bins ({preprocess.bins}) must equal camera.event_bins ({camera.event_bins})"
        if isinstance(preprocess, VoxelPreprocess) and preprocess.bins != camera.event_bins
        else None,
        f"world.site must be a maze's seed (0 or more) in world.kind 'maze', got {profile.world.site} "
        f"in {profile.world.kind!r}"
        if profile.world.site is not None and (profile.world.kind != "maze" or profile.world.site < 0)
        else None,
        "world.goal_distance_m and world.goal_angle_deg must be positive"
        if profile.world.goal_distance_m <= 0 or profile.world.goal_angle_deg <= 0
        else None,
        f"realtime.sched_fifo_priority must be 0..99, got {profile.realtime.sched_fifo_priority}"
        if not 0 <= profile.realtime.sched_fifo_priority <= 99
        else None,
        "model.intra_op_threads must be at least 1" if profile.model.intra_op_threads < 1 else None,
        f"teleop.input_timeout_ms ({profile.teleop.input_timeout_ms:g}) must be 0 (the TTL less one period) or "
        f"from one period ({period_ms:.1f} ms) to actuation.ttl_ms ({act.ttl_ms})"
        if profile.teleop.input_timeout_ms != 0 and not period_ms <= profile.teleop.input_timeout_ms <= act.ttl_ms
        else None,
        "web.page_fps must be positive" if profile.web.page_fps <= 0 else None,
        *_model_problems(profile),
    ]


def _speed_share_problems(profile: Profile) -> list[str | None]:
    steering, classes = profile.steering, len(profile.steering.classes_deg)
    shares = {"classes_forward": steering.classes_forward, "classes_lateral": steering.classes_lateral}
    return [
        *(
            f"steering.{key} needs one value per class ({classes}) in -1..1, got {list(values)}"
            if values and (len(values) != classes or any(abs(v) > 1 for v in values))
            else None
            for key, values in shares.items()
        ),
        f"steering.classes_lateral moves the base sideways, and plant.kind {profile.plant.kind!r} cannot: "
        "use a holonomic plant"
        if any(steering.classes_lateral) and profile.plant.kind != "holonomic"
        else None,
    ]


def _model_problems(profile: Profile) -> list[str | None]:
    model, infer_ms = profile.model, profile.budget.infer_ms
    names = [stage.name for stage in model.stages]
    shares = sum(stage.budget_ms for stage in model.stages)
    return [
        "set one of model.path (one model) and model.stages (a pipeline)" if bool(model.path) == bool(names) else None,
        f"model.stages names must be distinct words, got {names}"
        if len(set(names)) != len(names) or not all(n.isidentifier() for n in names)
        else None,
        "model.stages budget_ms must be positive" if any(s.budget_ms <= 0 for s in model.stages) else None,
        f"model.stages budget_ms add up to {shares:g}, more than budget.infer_ms ({infer_ms:g})"
        if shares > infer_ms
        else None,
        "model.contract_from_profile runs one model, not a pipeline" if names and model.contract_from_profile else None,
    ]
