"""A model driving its simulated world through ArduPilot's own firmware (SITL): the world renders
where the vehicle reports itself, so that the autopilot's steering and speed controllers are in the
loop (docs/mavlink.md). One fresh SITL per course, in real time.

    python tools/mavlink_closed_loop.py --sitl ../shared/sitl --profile spherical --seeds 0..9
"""

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from firmware_bridge.mavlink.sitl import Sitl, sitl_folder

NAVRUN = str(Path(sys.executable).with_name("navrun"))
COURSE_TIMEOUT_S = 600


def seeds(text: str) -> list[int]:
    first, _, last = text.partition("..")
    return list(range(int(first), int(last or first) + 1))


def course(folder: Path, profile: str, seed: int, instance: int) -> dict:
    sitl = Sitl(folder, instance).start()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            report_path = Path(tmp) / "run.json"
            command = [NAVRUN, "--profile", profile, "--sim", "--sim-seed", str(seed), "--port", sitl.url]
            command += ["--quiet", "--report", str(report_path)]
            run = subprocess.run(
                command, capture_output=True, text=True, timeout=COURSE_TIMEOUT_S, stdin=subprocess.DEVNULL
            )
            if run.returncode != 0 or not report_path.exists():
                raise RuntimeError(f"seed {seed}: navrun exited {run.returncode}: {run.stderr.strip()[-500:]}")
            report = json.loads(report_path.read_text())
    finally:
        sitl.stop()
    sim = report["sim"]
    return {
        "seed": seed,
        "result": sim["result"],
        "completion": sim["completion"],
        "collisions": sim["collisions"],
        "distance_m": sim["distance_m"],
        "time_s": sim["time_s"],
        "deadline_misses": report["deadline_misses"],
        "safe_stops": report["safe_stops"],
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sitl", type=Path, default=Path("../shared/sitl"), help="folder with ardurover")
    parser.add_argument("--profile", default="spherical")
    parser.add_argument("--seeds", default="0..9", help="course seeds, FIRST..LAST")
    parser.add_argument("--json", type=Path, help="write every course here")
    options = parser.parse_args()
    folder = sitl_folder(options.sitl)
    if folder is None:
        print(f"mavlink_closed_loop: no ardurover in {options.sitl}", file=sys.stderr)
        return 2
    rows = []
    for seed in seeds(options.seeds):
        row = course(folder, options.profile, seed, instance=130)  # clear of the tests: they take 1 to 100
        rows.append(row)
        print(
            f"seed {seed}: {row['result']}, completion {row['completion']:.3f}, collisions {row['collisions']}, "
            f"{row['distance_m']} m in {row['time_s']} s, deadline misses {row['deadline_misses']}",
            flush=True,
        )
    finished = sum(row["result"] == "finished" for row in rows)
    print(
        f"{options.profile} through SITL, seeds {options.seeds}: mean completion "
        f"{statistics.mean(row['completion'] for row in rows):.3f}, finished {finished}/{len(rows)}, "
        f"collisions {sum(row['collisions'] for row in rows)}"
    )
    if options.json:
        options.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
