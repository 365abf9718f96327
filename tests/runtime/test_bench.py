"""`navrun bench` end to end: the report, the per-tick CSV and the plot are well-formed. No timing is judged."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import cv2

NAVRUN = str(Path(sys.executable).with_name("navrun"))


def test_a_short_bench_writes_a_whole_report_a_row_per_tick_and_a_plot(tmp_path):
    report, table, plot = tmp_path / "r.json", tmp_path / "ticks.csv", tmp_path / "plot.png"
    outputs = ["--report", str(report), "--csv", str(table), "--plot", str(plot)]
    result = subprocess.run(
        [NAVRUN, "bench", "--profile", "spherical", "--frames", "300", "--quiet", *outputs],
        capture_output=True,
        text=True,
        timeout=120,
        stdin=subprocess.DEVNULL,
    )
    assert result.returncode == 0, result.stderr
    data = json.loads(report.read_text())
    assert data["frames"] == 300 and data["profile"] == "spherical"
    for series in ("end_to_end", "from_release", "wake_up"):
        assert set(data["latency_ms"][series]) == {"p50", "p99", "p999", "max"}
    bench = data["bench"]
    assert bench["ticks_recorded"] == 300 and bench["deadline_ms"] == 10.0
    assert set(bench["outside_infer_ms"]) == {"p50", "p99", "max"} and bench["outside_infer_ms"]["p50"] > 0
    assert set(bench["cpu"]) == {"user_s", "system_s", "percent_of_one_core", "involuntary_context_switches"}
    assert set(data["realtime"]) == {"sched_fifo", "cpu_affinity", "gc"}

    with table.open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 300
    assert list(rows[0])[:3] == ["t_s", "capture_us", "preprocess_us"] and "deadline_missed" in rows[0]
    times = [float(row["t_s"]) for row in rows]
    assert times == sorted(times) and times[0] == 0.0
    for row in rows:
        assert float(row["from_release_us"]) >= float(row["capture_us"]) >= 0
        assert row["action"] in {"DRIVE", "HOLD", "SAFE_STOP", "ARM"} and row["deadline_missed"] in {"0", "1"}
    assert sum(row["action"] == "DRIVE" for row in rows) == sum(row["end_to_end_us"] != "" for row in rows) > 0

    image = cv2.imread(str(plot))
    assert image is not None and image.shape == (800, 1100, 3)


def test_bench_refuses_a_bad_length_in_one_line(tmp_path):
    result = subprocess.run(
        [NAVRUN, "bench", "--profile", "spherical", "--frames", "0"], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 2 and result.stderr.strip() == "navrun bench: --frames must be positive, got 0"


def test_compare_gives_every_variant_a_ratio_against_the_default(tmp_path):
    report = tmp_path / "compare.json"
    result = subprocess.run(
        [NAVRUN, "bench", "--profile", "spherical", "--compare", "--frames", "300", "--report", str(report)],
        capture_output=True,
        text=True,
        timeout=300,
        stdin=subprocess.DEVNULL,
    )
    assert result.returncode == 0, result.stderr
    rows = json.loads(report.read_text())["compare"]["variants"]
    names = [row["variant"] for row in rows]
    bare_names = (
        "bare InferenceSession.run, back to back (infer)",
        "bare InferenceSession.run, at the loop's rate (infer)",
    )
    assert names[0] == "default (the profile's)" and set(bare_names) <= set(names)
    assert {"2 threads, spinning off", "1 thread, spinning on", "preprocess alone, linear (preprocess)"} <= set(names)
    assert rows[0]["infer_p99_ratio"] == 1.0 and rows[0]["preprocess_p99_ratio"] == 1.0
    # A block that never armed in time (a loaded machine) has no end-to-end samples, and no ratio.
    assert rows[0]["end_to_end_p99_ratio"] in (1.0, None)
    for name in bare_names:
        bare = rows[names.index(name)]
        assert bare["infer_p99_ratio"] > 0 and bare["end_to_end"]["p50"] is None  # a stage alone has no loop
    assert "| default (the profile's) |" in result.stdout
    compared = json.loads(report.read_text())["compare"]
    for key, words in (("bare", "back to back"), ("paced_bare", "paced at the loop's rate")):
        ratio = compared[f"end_to_end_p99_over_{key}_session_p99"]
        assert ratio is None or (ratio > 0 and f"{ratio:.2f}x the p99 of the bare session {words}" in result.stdout)


def test_bench_preprocess_times_every_standardisation_a_colour_allows_and_none_for_depth():
    def rows(profile: str) -> list[str]:
        result = subprocess.run(
            [NAVRUN, "bench-preprocess", "--profile", profile, "--iterations", "2"],
            capture_output=True,
            text=True,
            timeout=120,
            stdin=subprocess.DEVNULL,
        )
        assert result.returncode == 0, result.stderr
        return [line.split()[0] for line in result.stdout.splitlines()[1:]]

    spherical = rows("spherical")
    assert spherical[spherical.index("standardise,") + 1 :] == ["dataset", "frame", "contrast", "chroma_axes"]
    assert "standardise," not in rows("scooter")
