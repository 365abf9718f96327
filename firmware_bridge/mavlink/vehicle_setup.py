"""What an ArduPilot Rover needs before navrun drives it: the guard script, and the parameters that
run it and tell it navrun's system id. `navrun service install` writes both; `navrun check` reads the
vehicle's values and names any that are wrong."""

from importlib import resources
from pathlib import Path

GUARD_SCRIPT = "navrun_guard.lua"
PARAM_FILE = "navrun.parm"
MAX_GUARD_MS = 400  # NAVR_MAX_MS above this could miss the 0.5 s bound when the expiry is lost


def guard_script() -> bytes:
    return resources.files("firmware_bridge.mavlink").joinpath(GUARD_SCRIPT).read_bytes()


def required_params(system_id: int) -> dict[str, float]:
    """The values navrun needs; NAVR_* exist once the script has run once (a reboot after SCR_ENABLE)."""
    return {"SCR_ENABLE": 1, "NAVR_SYSID": system_id}


def param_file(system_id: int) -> str:
    lines = [
        "# navrun on this autopilot (docs/mavlink.md). Load with a ground station, reboot, load again:",
        "# the NAVR_ parameters exist only once the guard script has run.",
        "SCR_ENABLE 1",
        "# navrun's link.mavlink_system_id",
        f"NAVR_SYSID {system_id}",
        "# the longest a target is obeyed after it arrived, whatever its expiry says",
        "NAVR_MAX_MS 300",
    ]
    return "\n".join(lines) + "\n"


def write_setup(folder: Path, system_id: int) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    script, params = folder / GUARD_SCRIPT, folder / PARAM_FILE
    script.write_bytes(guard_script())
    params.write_text(param_file(system_id))
    return [script, params]


def param_problems(values: dict[str, float], system_id: int) -> list[str]:
    """What is wrong in the vehicle's parameters, in words; [] if nothing."""
    problems = []
    for name, want in required_params(system_id).items():
        have = values.get(name)
        if have is None:
            hint = "the guard script has not run: copy it to APM/scripts and reboot" if name.startswith("NAVR_") else ""
            problems.append(f"{name} not found{'; ' + hint if hint else ''}")
        elif have != want:
            problems.append(f"{name} is {have:g}, navrun needs {want:g}")
    limit = values.get("NAVR_MAX_MS")
    if limit is not None and limit > MAX_GUARD_MS:
        problems.append(f"NAVR_MAX_MS is {limit:g}: at most {MAX_GUARD_MS} keeps a stop within 0.5 s")
    return problems
