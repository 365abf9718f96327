from pathlib import Path

import pytest

from profiles import ProfileError, available_profiles, load_profile
from profiles.loader import PROFILE_DIR
from profiles.schema import Steering


def test_bundled_profiles():
    assert available_profiles() == ["event", "goal", "maze", "scooter", "spherical"]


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
    message = _error(_replace(tmp_path, "ttl_ms = 180", "ttl_msec = 180"))
    assert "unknown key 'actuation.ttl_msec'" in message and "did you mean 'actuation.ttl_ms'" in message


def test_unknown_top_level_key(tmp_path):
    assert "unknown key 'rate'" in _error(_replace(tmp_path, "rate_hz = 16", "rate_hz = 16\nrate = 3"))


def test_wrong_type(tmp_path):
    assert "rate_hz must be float, got str" in _error(_replace(tmp_path, "rate_hz = 16", 'rate_hz = "fast"'))


def test_bool_is_not_an_int(tmp_path):
    assert "baud must be int, got bool" in _error(_replace(tmp_path, "baud = 115200", "baud = true"))


def test_missing_key(tmp_path):
    assert "missing key 'actuation.ttl_ms'" in _error(_replace(tmp_path, "ttl_ms = 180", ""))


def test_ttl_over_the_protocol_cap(tmp_path):
    assert "protocol cap" in _error(_replace(tmp_path, "ttl_ms = 180", "ttl_ms = 250"))


def test_ttl_shorter_than_a_period(tmp_path):
    assert "must exceed one period" in _error(_replace(tmp_path, "ttl_ms = 180", "ttl_ms = 50"))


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
    expected = "unknown profile 'nosuch'; available profiles: event, goal, maze, scooter, spherical"
    with pytest.raises(ProfileError, match=expected):
        load_profile("nosuch")


def test_missing_file():
    with pytest.raises(ProfileError, match="no such profile file"):
        load_profile("/nonexistent/x.toml")


def test_budget_over_the_period(tmp_path):
    message = _error(_replace(tmp_path, "total_ms = 10.0", "total_ms = 12.0", base="spherical"))
    assert "budget.total_ms (12.0) exceeds the period (10.00 ms at 100 Hz)" in message


def test_a_stage_budget_over_the_total(tmp_path):
    message = _error(_replace(tmp_path, "infer_ms = 4.0", "infer_ms = 11.0", base="spherical"))
    assert "budget.infer_ms (11.0) exceeds budget.total_ms (10.0)" in message


def test_an_even_median_window(tmp_path):
    assert "filter.window must be odd" in _error(_replace(tmp_path, "window = 3", "window = 4"))


def test_preprocess_must_fit_the_camera(tmp_path):
    message = _error(_replace(tmp_path, 'format = "depth16_mm"', 'format = "bgr8"'))
    assert "preprocess.kind 'depth' does not fit camera.format 'bgr8'" in message


@pytest.mark.parametrize("standardise", ["contrast", "chroma_axes"])
def test_chroma_standardising_needs_a_yuv_input(tmp_path, standardise):
    message = _error(_replace(tmp_path, 'color = "bgr"', f'color = "bgr"\nstandardise = "{standardise}"', base="maze"))
    assert f"preprocess.standardise '{standardise}' needs preprocess.color 'yuv', got 'bgr'" in message


def test_an_event_camera_needs_voxel_preprocessing_with_its_bins(tmp_path):
    message = _error(_replace(tmp_path, 'format = "depth16_mm"', 'format = "events"'))
    assert "preprocess.kind 'depth' does not fit camera.format 'events'" in message
    voxel = 'kind = "voxel"\nwidth = 64\nheight = 48\ninterpolation = "area"\nbins = 4\n'
    events = _replace(tmp_path, 'format = "depth16_mm"', 'format = "events"').read_text()
    events = events.replace(
        'kind = "depth"\nwidth = 64\nheight = 48\ninterpolation = "nearest"\nclip_m = 15.0\n', voxel
    )
    path = tmp_path / "events.toml"
    path.write_text(events)
    assert "preprocess.bins (4) must equal camera.event_bins (5)" in _error(path)
    path.write_text(events.replace("bins = 4", "bins = 5"))
    assert load_profile(str(path)).preprocess.bins == 5


def test_a_taught_site_is_a_maze_seed(tmp_path):
    assert load_profile("event").world.site == 32 and load_profile("maze").world.site is None
    message = _error(_replace(tmp_path, 'kind = "corridor"', 'kind = "corridor"\nsite = 3'))
    assert "world.site must be a maze's seed (0 or more) in world.kind 'maze', got 3 in 'corridor'" in message
    message = _error(_replace(tmp_path, "site = 32", "site = -1", base="event"))
    assert "got -1 in 'maze'" in message


def test_each_class_speed_share_is_checked_and_only_a_holonomic_base_strafes(tmp_path):
    goal = load_profile("goal")
    assert goal.steering.speed_shares == ((1, -1, 0, 0, 0, 0), (0, 0, 1, -1, 0, 0))
    assert load_profile("maze").steering.speed_shares == ((1.0,) * 3, (0.0,) * 3)
    message = _error(_replace(tmp_path, "classes_forward = [1, -1, 0, 0, 0, 0]", "classes_forward = [1, -1]", "goal"))
    assert "steering.classes_forward needs one value per class (6) in -1..1, got [1.0, -1.0]" in message
    message = _error(_replace(tmp_path, 'kind = "holonomic"', 'kind = "unicycle"', "goal"))
    assert "steering.classes_lateral moves the base sideways, and plant.kind 'unicycle' cannot" in message


def test_each_class_is_named_by_what_it_does():
    assert load_profile("goal").steering.class_names == (
        "forward", "backward", "strafe left", "strafe right", "rotate CCW", "rotate CW",
    )  # fmt: skip
    assert load_profile("maze").steering.class_names == ("right 45 deg", "forward", "left 45 deg")
    mixed = Steering((10.0, 0.0, -20.0, 0.0), (-1.0, 0.0, 0.0, 0.0), (0.0, 1.0, -1.0, 0.0))
    assert mixed.class_names == ("backward, left 10 deg", "strafe left", "strafe right, right 20 deg", "stop")


def test_layers_apply_in_order_and_later_wins(tmp_path):
    system = tmp_path / "etc"
    system.mkdir()
    (system / "scooter.toml").write_text("[actuation]\nspeed_mps = 1.0\nmax_speed_mps = 1.8\n")
    first = tmp_path / "a.toml"
    first.write_text("[actuation]\nspeed_mps = 1.2\n")
    second = tmp_path / "b.toml"
    second.write_text('[link]\nurl = "/dev/ttyACM0"\n')
    profile = load_profile("scooter", [first, second], ["actuation.speed_mps=0.4"], system_dir=system)
    assert profile.actuation.speed_mps == 0.4  # --set beats --config beats /etc beats the profile
    assert profile.actuation.max_speed_mps == 1.8  # from /etc, untouched by the later layers
    assert profile.link.url == "/dev/ttyACM0"
    assert profile.steering.classes_deg[0] == -5.0  # everything else from the profile
    assert load_profile("scooter", [first], system_dir=system).actuation.speed_mps == 1.2


def test_set_values_are_toml_and_bare_words_are_strings():
    profile = load_profile("spherical", sets=["link.url=/dev/ttyUSB0", "realtime.cpu_affinity=[1]", "rate_hz=50"])
    assert profile.link.url == "/dev/ttyUSB0" and profile.realtime.cpu_affinity == (1,) and profile.rate_hz == 50


def test_a_set_with_an_unknown_key_suggests_the_nearest():
    with pytest.raises(ProfileError, match=r"did you mean 'actuation\.speed_mps'") as info:
        load_profile("spherical", sets=["actuation.sped_mps=1"])
    assert "--set actuation.sped_mps=1" in str(info.value)


def test_a_malformed_set():
    with pytest.raises(ProfileError, match="expected key=value"):
        load_profile("spherical", sets=["speed"])


def test_a_missing_config_file(tmp_path):
    with pytest.raises(ProfileError, match="no such config file"):
        load_profile("spherical", [tmp_path / "nope.toml"])
