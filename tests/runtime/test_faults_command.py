"""`navrun faults`: the fast subset of the fault matrix, as CI runs it, end to end."""

import json
import subprocess

from .test_drive import NAVRUN


def test_the_fast_subset_of_the_fault_matrix_passes_and_reports_each_scenario(tmp_path):
    report = tmp_path / "faults.json"
    result = subprocess.run(
        [NAVRUN, "faults", "--fast", "--report", str(report)],
        capture_output=True,
        text=True,
        timeout=600,
        stdin=subprocess.DEVNULL,
    )
    scenarios = json.loads(report.read_text())["scenarios"]
    failed = {s["name"]: s["observed"] for s in scenarios if not s["passed"]}
    assert result.returncode == 0 and not failed, (failed, result.stderr[-2000:])
    names = {s["name"] for s in scenarios}
    assert {"camera-frozen", "model-nonfinite", "link-corruption", "link-version", "host-sigterm"} <= names
    corruption = next(s for s in scenarios if s["name"] == "link-corruption")["measurements"]
    assert corruption["forged_commands"] == 0 and corruption["errors_detected"] > 0
    assert "| link-corruption |" in result.stdout
    assert f"{len(scenarios)}/{len(scenarios)} scenarios passed" in result.stdout


def test_an_unknown_scenario_is_one_line_and_exit_2():
    result = subprocess.run(
        [NAVRUN, "faults", "--only", "link-nope"], capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL
    )
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        "navrun faults: unknown scenario link-nope; navrun faults --list names them"
    ]


def test_the_link_scenarios_pass_against_the_c_firmware_and_the_report_names_it(tmp_path):
    report = tmp_path / "faults.json"
    command = [NAVRUN, "faults", "--firmware", "c", "--only", "link-corruption", "--only", "link-version"]
    result = subprocess.run(
        [*command, "--report", str(report)], capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL
    )
    written = json.loads(report.read_text())
    assert result.returncode == 0, result.stderr[-2000:]
    assert written["firmware"] == "c"
    assert [(s["name"], s["passed"]) for s in written["scenarios"]] == [
        ("link-corruption", True),
        ("link-version", True),
    ]
    corruption = written["scenarios"][0]["measurements"]
    assert corruption["forged_commands"] == 0 and corruption["errors_detected"] > 0
