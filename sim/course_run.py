"""One evaluation course: a `navrun --sim --lockstep` run in its own process, and what it left.

The same function drives a course here (`navrun eval --jobs N`) and on a Ray worker
(sim/ray_courses.py), so a course's row is the same wherever it ran.
"""

import json
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from runtime.processes import NAVRUN

COURSE_TIMEOUT_S = 1800.0  # a course that takes longer than this has hung


@dataclass(frozen=True)
class Course:
    profile: str  # a bundled name or a .toml
    style: str  # a style name or a style .toml
    model: str | None  # --model: a file, or NAME=FILE
    sim_length: float | None
    seed: int

    def command(self, report: Path) -> list[str]:
        return [
            sys.executable, "-m", NAVRUN, "--profile", self.profile, "--sim", "--lockstep", "--quiet",
            "--sim-seed", str(self.seed), "--sim-style", self.style, "--report", str(report),
            *(["--model", self.model] if self.model else []),
            *(["--sim-length", str(self.sim_length)] if self.sim_length else []),
        ]  # fmt: skip


def drive_course(course: Course, out: Path, env: dict[str, str] | None = None) -> dict[str, Any]:
    """Drive the course, leaving out/seedN.json (its report) and out/seedN.log (its output).
    The row: the seed, the exit status (None if it hung), the wall time, the report (None if it
    left none) and the log's path. env: the run's environment, None for this process's."""
    report_path, log_path = out / f"seed{course.seed}.json", out / f"seed{course.seed}.log"
    report_path.unlink(missing_ok=True)
    began = time.monotonic()
    with log_path.open("w", encoding="utf-8") as log:
        try:
            code = subprocess.run(course.command(report_path), stdout=log, stderr=log, stdin=subprocess.DEVNULL,
                                  timeout=COURSE_TIMEOUT_S, check=False, env=env).returncode  # fmt: skip
        except subprocess.TimeoutExpired:
            code = None
    report = json.loads(report_path.read_text(encoding="utf-8")) if report_path.exists() else None
    return {"seed": course.seed, "exit": code, "wall_s": round(time.monotonic() - began, 1), "report": report,
            "log": str(log_path), "attempts": 1}  # fmt: skip
