"""Load a platform profile from TOML into frozen dataclasses. Standard library only.

Every problem is reported as one ProfileError line naming the file, the key and what is wrong.
"""

import tomllib
from pathlib import Path

from profiles.schema import Profile
from profiles.validate import build_dataclass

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
    profile = build_dataclass(Profile, data, str(path), ProfileError)
    _check_semantics(profile, path)
    return profile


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
