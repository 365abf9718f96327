"""Load a platform profile from TOML into frozen dataclasses. Standard library only.

Every problem is reported as one ProfileError line naming the file, the key and what is wrong.
"""

import dataclasses
import difflib
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, Literal, get_args, get_origin, get_type_hints

from profiles.schema import Profile

PROFILE_DIR = Path(__file__).resolve().parent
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


def load_profile(name_or_path: str) -> Profile:
    """A bundled profile by name (spherical, scooter) or any profile by its .toml path."""
    path = profile_path(name_or_path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ProfileError(f"{path}: not valid TOML: {exc}") from exc
    profile = _build(Profile, data, path, "")
    _check_semantics(profile, path)
    return profile


def _build(cls: type, data: Any, path: Path, where: str) -> Any:
    label = where or "the top level"
    if not isinstance(data, dict):
        raise ProfileError(f"{path}: {label} must be a table, got {type(data).__name__}")
    hints = get_type_hints(cls)
    known = {f.name: f for f in dataclasses.fields(cls)}
    for key in data:
        if key not in known:
            near = difflib.get_close_matches(key, known, n=1)
            hint = (
                f"; did you mean {_dotted(where, near[0])!r}?"
                if near
                else f"; valid keys: {', '.join(known)}"
            )
            raise ProfileError(f"{path}: unknown key {_dotted(where, key)!r}{hint}")
    values = {}
    for name, field in known.items():
        key = _dotted(where, name)
        if name not in data:
            if field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING:
                raise ProfileError(f"{path}: missing key {key!r}")
            continue
        values[name] = _coerce(hints[name], data[name], path, key)
    return cls(**values)


def _coerce(hint: Any, value: Any, path: Path, key: str) -> Any:
    origin = get_origin(hint)
    if origin in (types.UnionType, typing.Union):
        return _build(_pick_variant(get_args(hint), value, path, key), value, path, key)
    if dataclasses.is_dataclass(hint):
        return _build(hint, value, path, key)
    if origin is Literal:
        if value not in get_args(hint):
            raise ProfileError(f"{path}: {key} must be one of {list(get_args(hint))}, got {value!r}")
        return value
    if origin is tuple:
        if not isinstance(value, list):
            raise ProfileError(f"{path}: {key} must be an array, got {type(value).__name__}")
        item = get_args(hint)[0]
        return tuple(_coerce(item, v, path, f"{key}[{i}]") for i, v in enumerate(value))
    if hint is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if not isinstance(value, hint) or (hint is int and isinstance(value, bool)):
        raise ProfileError(f"{path}: {key} must be {hint.__name__}, got {type(value).__name__} {value!r}")
    return value


def _pick_variant(variants: tuple[type, ...], value: Any, path: Path, key: str) -> type:
    kinds = {get_args(get_type_hints(v)["kind"])[0]: v for v in variants}
    kind = value.get("kind") if isinstance(value, dict) else None
    if kind not in kinds:
        raise ProfileError(f"{path}: {key}.kind must be one of {sorted(kinds)}, got {kind!r}")
    return kinds[kind]


def _dotted(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _check_semantics(profile: Profile, path: Path) -> None:
    period_ms = 1000.0 / profile.rate_hz if profile.rate_hz > 0 else float("inf")
    problems = []
    if profile.rate_hz <= 0:
        problems.append(f"rate_hz must be positive, got {profile.rate_hz}")
    act = profile.actuation
    if not 0 < act.ttl_ms <= MAX_TTL_MS:
        problems.append(f"actuation.ttl_ms must be in 1..{MAX_TTL_MS} (protocol cap), got {act.ttl_ms}")
    elif act.ttl_ms <= period_ms:
        problems.append(
            f"actuation.ttl_ms ({act.ttl_ms}) must exceed one period ({period_ms:.1f} ms) "
            "or every command expires before the next"
        )
    if not profile.steering.classes_deg:
        problems.append("steering.classes_deg must not be empty")
    wide = [v for v in profile.steering.classes_deg if abs(v) > act.max_steer_deg]
    if wide:
        problems.append(f"steering.classes_deg {wide} exceed actuation.max_steer_deg ({act.max_steer_deg})")
    if not 0 <= act.speed_mps <= act.max_speed_mps:
        problems.append(f"actuation.speed_mps must be in 0..max_speed_mps ({act.max_speed_mps})")
    if profile.link.telemetry_timeout_ms <= 0 or profile.link.write_timeout_ms <= 0:
        problems.append("link.telemetry_timeout_ms and link.write_timeout_ms must be positive")
    if problems:
        raise ProfileError(f"{path}: {problems[0]}")
