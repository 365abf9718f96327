"""What an autopilot needs for navrun, and the words for what it lacks."""

from firmware_bridge.mavlink.vehicle_setup import param_problems, write_setup


def test_a_vehicle_set_up_as_written_has_no_problems(tmp_path):
    script, params = write_setup(tmp_path, 245)
    assert script.read_bytes().startswith(b"-- navrun's guard")
    values = {}
    for line in params.read_text().splitlines():
        if line and not line.startswith("#"):
            name, value = line.split()
            values[name] = float(value)
    assert values == {"SCR_ENABLE": 1, "NAVR_SYSID": 245, "NAVR_MAX_MS": 300}
    assert param_problems(values, 245) == []


def test_each_wrong_parameter_is_named():
    problems = param_problems({"SCR_ENABLE": 1, "NAVR_SYSID": 1, "NAVR_MAX_MS": 3000}, 245)
    assert problems == [
        "NAVR_SYSID is 1, navrun needs 245",
        "NAVR_MAX_MS is 3000: at most 400 keeps a stop within 0.5 s",
    ]
