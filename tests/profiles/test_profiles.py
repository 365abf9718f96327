from pathlib import Path

import pytest

from profiles import ProfileError, available_profiles, load_profile
from profiles.loader import PROFILE_DIR


def test_bundled_profiles():
    assert available_profiles() == ["scooter", "spherical"]


def test_seed_defaults():
    spherical, scooter = load_profile("spherical"), load_profile("scooter")
    assert spherical.rate_hz == 100 and len(spherical.steering.classes_deg) == 7
    assert spherical.steering.classes_deg == (-90, -60, -30, 0, 30, 60, 90)
    assert scooter.rate_hz == 16 and scooter.steering.classes_deg == tuple(float(d) for d in range(-5, 6))
    assert spherical.plant.kind == "unicycle" and scooter.plant.kind == "stepper_handlebar"
    assert spherical.period_ns == 10_000_000


def _write(tmp_path: Path, text: str, base: str = "scooter") -> Path:
    path = tmp_path / "custom.toml"
    path.write_text((PROFILE_DIR / f"{base}.toml").read_text() + text)
    return path


def _replace(tmp_path: Path, old: str, new: str, base: str = "scooter") -> Path:
    source = (PROFILE_DIR / f"{base}.toml").read_text()
    assert old in source
    path = tmp_path / "custom.toml"
    path.write_text(source.replace(old, new))
    return path


def _error(path: Path) -> str:
    with pytest.raises(ProfileError) as info:
        load_profile(str(path))
    message = str(info.value)
    assert "\n" not in message and str(path) in message
    return message


def test_unknown_key_suggests_the_nearest(tmp_path):
    message = _error(_replace(tmp_path, "ttl_ms = 200", "ttl_msec = 200"))
    assert "unknown key 'actuation.ttl_msec'" in message and "did you mean 'actuation.ttl_ms'" in message


def test_unknown_top_level_key(tmp_path):
    assert "unknown key 'rate'" in _error(_replace(tmp_path, "rate_hz = 16", "rate_hz = 16\nrate = 3"))


def test_wrong_type(tmp_path):
    assert "rate_hz must be float, got str" in _error(_replace(tmp_path, "rate_hz = 16", 'rate_hz = "fast"'))


def test_bool_is_not_an_int(tmp_path):
    assert "baud must be int, got bool" in _error(_replace(tmp_path, "baud = 115200", "baud = true"))


def test_missing_key(tmp_path):
    assert "missing key 'actuation.ttl_ms'" in _error(_replace(tmp_path, "ttl_ms = 200", ""))


def test_ttl_over_the_protocol_cap(tmp_path):
    assert "protocol cap" in _error(_replace(tmp_path, "ttl_ms = 200", "ttl_ms = 250"))


def test_ttl_shorter_than_a_period(tmp_path):
    assert "must exceed one period" in _error(_replace(tmp_path, "ttl_ms = 200", "ttl_ms = 50"))


def test_steering_beyond_the_limit(tmp_path):
    assert "exceed actuation.max_steer_deg" in _error(_replace(tmp_path, "max_steer_deg = 5", "max_steer_deg = 4"))


def test_unknown_plant_kind(tmp_path):
    message = _error(_replace(tmp_path, 'kind = "stepper_handlebar"', 'kind = "hovercraft"'))
    assert "plant.kind must be one of" in message


def test_plant_keys_are_checked_against_its_kind(tmp_path):
    message = _error(_replace(tmp_path, 'kind = "stepper_handlebar"', 'kind = "unicycle"'))
    assert "unknown key 'plant.steps_per_deg'" in message


def test_bad_toml(tmp_path):
    assert "not valid TOML" in _error(_write(tmp_path, "\n[[[broken"))


def test_unknown_profile_lists_the_available_ones():
    with pytest.raises(ProfileError, match="unknown profile 'nosuch'; available profiles: scooter, spherical"):
        load_profile("nosuch")


def test_missing_file():
    with pytest.raises(ProfileError, match="no such profile file"):
        load_profile("/nonexistent/x.toml")
