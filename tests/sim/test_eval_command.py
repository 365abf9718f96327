"""`navrun eval`: courses through the real loop, a table, a JSON summary and a map per course."""

import json
import subprocess
import sys
from pathlib import Path

import cv2

from sim.evaluate import format_table
from sim.intervals import wilson_interval
from sim.seeds import parse_seeds

NAVRUN = str(Path(sys.executable).with_name("navrun"))


def test_eval_drives_each_seed_and_writes_the_summary_and_maps(tmp_path):
    out = tmp_path / "eval"
    result = subprocess.run(
        [NAVRUN, "eval", "--profile", "scooter", "--seeds", "3..4", "--sim-length", "12", "--jobs", "2",
         "--out", str(out)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seeds"] == [3, 4] and len(summary["courses"]) == 2
    assert all(c["result"] in {"finished", "collision", "off_course", "timeout"} for c in summary["courses"])
    mean = sum(c["completion"] for c in summary["courses"]) / 2
    assert abs(summary["mean_completion"] - mean) < 1e-3
    low, high = summary["mean_completion_95"]
    assert low <= summary["mean_completion"] <= high
    assert f"mean completion {summary['mean_completion']:.3f} (95 %: {low:.3f} to {high:.3f})" in result.stdout
    finished = sum(c["result"] == "finished" for c in summary["courses"])
    assert summary["finish_rate_95"] == [round(v, 4) for v in wilson_interval(finished, 2)]
    assert result.stdout.count("\n| 3 |") + result.stdout.count("\n| 4 |") == 2
    assert "courses [" in result.stderr and "2/2" in result.stderr  # the progress, one line per course off a tty
    for seed in (3, 4):
        image = cv2.imread(str(out / f"seed{seed}.png"))
        assert image is not None and image.shape[0] > 300
    figure = cv2.imread(str(out / "summary.png"))
    assert figure is not None and figure.shape[1] == 1200


def test_compare_drives_both_models_on_the_same_seeds_and_tests_them_pair_by_pair(tmp_path):
    """One model against a copy of itself: the same courses, so no course tells them apart."""
    copy = tmp_path / "elsewhere" / "scooter.onnx"
    copy.parent.mkdir()
    copy.write_bytes((Path(__file__).parents[2] / "profiles" / "scooter.onnx").read_bytes())
    out = tmp_path / "cmp"
    result = subprocess.run(
        [NAVRUN, "eval", "--profile", "scooter", "--compare", "profiles/scooter.onnx", str(copy), "--seeds", "3..4",
         "--sim-length", "12", "--jobs", "2", "--out", str(out)],
        capture_output=True, text=True, timeout=300, cwd=Path(__file__).parents[2],
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    comparison = json.loads((out / "compare.json").read_text())
    assert (comparison["first"], comparison["second"]) == ("scooter-1", "scooter-2")  # one name, two folders
    assert comparison["courses"] == 2 and comparison["only_first"] == comparison["only_second"] == []
    assert comparison["mcnemar_exact_p"] == 1.0 and comparison["mean_completion_difference"] == 0.0
    first, second = (json.loads((out / side / "summary.json").read_text()) for side in ("scooter-1", "scooter-2"))
    assert [c["completion"] for c in first["courses"]] == [c["completion"] for c in second["courses"]]
    assert first["model"] == "profiles/scooter.onnx" and second["model"] == str(copy)
    assert "no course was finished by one and not the other" in result.stdout
    assert "4/4" in result.stderr  # one bar through both models' courses


def test_compare_refuses_in_one_line_what_it_cannot_drive(tmp_path):
    for args, message in (
        (["--compare", "a.onnx", "b.onnx"], "--compare a.onnx: a model needs --profile, the profile it drives"),
        (["--profile", "scooter", "--model", "x.onnx", "--compare", "scooter", "maze"],
         "--compare A B names both models; it takes no --model"),
        ([], "--profile is needed (or --compare A B with two profiles)"),
        (["--profile", "maze", "--compare", "scooter", "maze"],
         "--compare A B of two profiles takes no --profile: each profile drives its own model"),
    ):  # fmt: skip
        result = subprocess.run([NAVRUN, "eval", *args, "--out", str(tmp_path / "never")], capture_output=True,
                                text=True, timeout=60)  # fmt: skip
        assert result.returncode == 2 and result.stderr.strip() == f"navrun eval: {message}"
    assert not (tmp_path / "never").exists()


def test_bad_seeds_are_one_line():
    result = subprocess.run([NAVRUN, "eval", "--profile", "scooter", "--seeds", "5..2"], capture_output=True,
                            text=True, timeout=60)  # fmt: skip
    assert result.returncode == 2
    assert result.stderr.strip() == "navrun eval: seeds '5..2': '5..2' must count up from 0 or more"


def test_a_missing_model_is_one_line_before_any_course(tmp_path):
    missing = tmp_path / "model.onnx"
    result = subprocess.run([NAVRUN, "eval", "--profile", "scooter", "--model", str(missing), "--out",
                             str(tmp_path / "eval")], capture_output=True, text=True, timeout=60)  # fmt: skip
    assert result.returncode == 2
    assert result.stderr.strip() == f"navrun eval: --model {missing}: no such file"
    assert not (tmp_path / "eval").exists()


def test_seed_ranges():
    assert parse_seeds("0..3,7") == [0, 1, 2, 3, 7]
    assert parse_seeds("12") == [12]


def _course(seed: int, reached: int, passed: int) -> dict:
    return {"seed": seed, "result": "finished", "completion": 1.0, "collisions": 0, "junctions_reached": reached,
            "junctions_passed": passed, "distance_m": 10.0, "mean_abs_heading_error_deg": 5.0,
            "deadline_misses": 0}  # fmt: skip


def _table(courses: list[dict]) -> list[str]:
    reached = sum(c["junctions_reached"] for c in courses)
    passed = sum(c["junctions_passed"] for c in courses)
    choice = {"reached": reached, "passed": passed, "accuracy": passed / reached if reached else None}
    summary = {"profile": "p", "style": "default", "mean_completion": 1.0, "mean_completion_95": [1.0, 1.0],
               "finished": len(courses), "finish_rate_95": list(wilson_interval(len(courses), len(courses))),
               "collisions": 0, "path_selection": choice, "courses": courses}  # fmt: skip
    return format_table(summary).splitlines()


def test_the_junctions_column_shows_only_where_a_course_came_to_one():
    corridor = _table([_course(0, 0, 0), _course(1, 0, 0)])
    assert "junctions" not in "\n".join(corridor)
    assert (
        corridor[2] == "| seed | result | completion | distance m | heading error deg | collisions | deadline misses |"
    )
    assert corridor[4] == "| 0 | finished | 1.000 | 10.0 | 5.0 | 0 | 0 |"
    maze = _table([_course(0, 2, 2), _course(1, 0, 0)])
    assert maze[0] == (
        "p, style default: mean completion 1.000 (95 %: 1.000 to 1.000), 2/2 finished (95 %: 0.342 to 1.000), "
        "0 collisions, path selection 1.000 (2 of 2 junctions)"
    )
    assert "junctions passed" in maze[2] and maze[2].count("|") == maze[3].count("|") == maze[4].count("|")
    assert maze[4] == "| 0 | finished | 1.000 | 2/2 | 10.0 | 5.0 | 0 | 0 |"
    assert maze[5] == "| 1 | finished | 1.000 | 0/0 | 10.0 | 5.0 | 0 | 0 |"
