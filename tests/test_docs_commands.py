"""Every shell command in README.md and docs/*.md, run as a new user would, so the docs cannot drift.

Each document's fenced blocks run in order in a folder of their own, as a user working through the
page would: a recording made in one block is replayed in the next. Long commands are shortened by
their own flags (fewer frames, seeds or runs), never changed in what they do. A command this
machine cannot run (root on a robot, systemd as PID 1, a Jetson, tens of minutes of training) is in
NOT_RUN with the reason; every other command line must run, or the test says which one escaped.
Transcripts (`$ command` followed by its output) are checked against the output they quote, with
numbers, `...` and temporary names free.
"""

import re
import shlex
import shutil
import signal
import subprocess
import sys
import textwrap
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
NAVRUN = str(Path(sys.executable).with_name("navrun"))
PROGRAMS = ("navrun", "sudo", "python", "python3", "pip", "apt-get", "journalctl", "systemctl", ".", "/opt/navrun/")

NOISY_HIL = "a noisy line's own trips make its host-stall check a matter of chance"
# Commands not run here, by how they begin, and why.
NOT_RUN = {
    "sudo apt-get": "the set-up of a fresh machine, which .ci/run does",
    "apt-get install": "the set-up of a fresh machine, which .ci/run does",
    "python3 -m venv": "the set-up of a fresh machine, which .ci/run does",
    ". .venv/bin/activate": "the set-up of a fresh machine, which .ci/run does",
    "pip install": "the set-up of a fresh machine, which .ci/run does",
    "python -m pytest": "the tests themselves",
    "sudo .venv/bin/python tools/systemd_boot_test.py": "boots systemd as root: .ci/run runs it after the tests",
    "sudo python3 -m venv": "the robot's own set-up, as root: tools/systemd_boot_test.sh does it in a booted root",
    "sudo /opt/navrun/bin/pip": "the robot's own set-up (a Jetson's wheel index), as root",
    "sudo useradd": "a system account on the robot: tools/systemd_boot_test.sh adds it in a booted root",
    "sudo systemctl": "needs systemd as PID 1: tools/systemd_boot_test.sh runs it in a booted root",
    "systemctl": "needs systemd as PID 1: tools/systemd_boot_test.sh runs it in a booted root",
    "journalctl": "needs systemd as PID 1: tools/systemd_boot_test.sh runs it in a booted root",
    "sudo -u navrun strace": "finds a Jetson's GPU devices, on the Jetson",
    "navrun train-sim": "trains for tens of minutes (the model cards give each rebuild's time)",
    # The README says why these can fail by chance; tests/firmware_bridge/test_hil.py runs the same
    # faults at rates that keep a run decidable.
    "navrun hil --profile scooter --fault 'flip=0.01": NOISY_HIL,
    "navrun hil --firmware c --profile scooter --fault 'flip=0.01": NOISY_HIL,
    "navrun train --data DATASET": "needs a dataset of your own; tests/export trains on small ones",
    "navrun export --checkpoint": "needs a training run's checkpoint; tests/export exports them",
    "navrun check --profile scooter --port 'mavlink:": "needs an autopilot: tests/mavlink checks ArduPilot's SITL",
    "navrun --profile scooter --port 'mavlink:": "needs an autopilot and a camera: tests/mavlink drives SITL",
    "navrun hil --profile scooter --port mavlink:": "needs a rover: tests/mavlink runs it against ArduPilot's SITL",
    "navrun teleop": "waits for a person at the page: tests/runtime/web and tests/export/test_own_robot.py drive it",
    "navrun dataset from-recording drive-1": "needs one's own drives: tests/export/test_recording_dataset.py has some",
}
# Placeholders a user fills in, and what stands in for them here.
FILLED = {"VENDOR:PRODUCT": "0403:6001", "/opt/navrun/models/scooter-2.onnx": "scooter-2.onnx"}
# Flags that make a long command short, by the command they apply to.
SHORTER: list[tuple[str, str, str]] = [
    (r"^navrun (--profile|bench)", r"--frames \d+", "--frames 40"),
    (r"^navrun bench", r"--duration \d+", "--duration 2"),
    (r"^navrun bench .*--compare", r"--frames 40", "--frames 100"),
    (r"^navrun bench --profile \S+ --compare$", r"$", " --frames 100"),
    (r"^navrun hil --profile \S+ --duration", r"--duration \d+", "--duration 3"),  # no fault to wait for
    (r"^navrun soak", r"--duration \S+", "--duration 30s --fault-every 5"),
    (r"^navrun (eval|dataset sim)", r"--seeds (\d+)\.\.\d+", r"--seeds \1..\1"),
    (r"^navrun fuzz", r"--runs \d+", "--runs 2000"),
    (r"^navrun fuzz", r" --duration \d+", ""),
]
EXIT = {"navrun --profile spherical --set actuation.sped_mps=1": 2}  # a transcript of a refusal
PRINTS = {"MotorLink(LinkConfig(": "ARMED "}  # what a Python snippet's text says it prints, by a part of it


@dataclass
class Step:
    doc: str
    line: int
    kind: str  # "shell" or "python"
    text: str
    quoted: list[str] = field(default_factory=list)  # the output a transcript shows


def steps_of(doc: Path) -> list[Step]:
    """The commands of a document's fenced blocks in order, with any output they quote."""
    text = doc.read_text(encoding="utf-8")
    found: list[Step] = []
    for block in re.finditer(r"^([ \t]*)```([^\n]*)\n(.*?)^[ \t]*```", text, re.M | re.S):
        lang, body = block[2].strip(), textwrap.dedent(block[3])
        first_line = text[: block.start()].count("\n") + 2
        if lang == "python":
            found.append(Step(doc.name, first_line, "python", body))
            continue
        if lang not in ("", "sh", "bash", "console"):
            continue
        transcript: Step | None = None
        lines = body.splitlines()
        i = 0
        while i < len(lines):
            line, number = lines[i], first_line + i
            while line.endswith("\\") and i + 1 < len(lines):
                i += 1
                line = line[:-1].rstrip() + " " + lines[i].strip()
            i += 1
            stripped = line.strip()
            if stripped.startswith("$ "):
                transcript = Step(doc.name, number, "shell", stripped[2:])
                found.append(transcript)
            elif transcript is not None:
                transcript.quoted.append(stripped)
            elif stripped.startswith(PROGRAMS) and not stripped.startswith("navrun:"):
                found.append(Step(doc.name, number, "shell", stripped))
    return found


def reason_not_run(command: str) -> str | None:
    command = _filled(command)
    for start, reason in NOT_RUN.items():
        if command.startswith(start):
            return reason
    if re.search(r"\[|\||\s[A-Z]\b|\b[A-Z][A-Z_]{2,}\b", _without_comment(command)):
        return "a synopsis: its capitals and brackets stand for what the user gives"
    return None


def _without_comment(command: str) -> str:
    return " ".join(shlex.split(command, comments=True))


def _filled(command: str) -> str:
    for placeholder, value in FILLED.items():
        command = command.replace(placeholder, value)
    return command


def _plain(command: str) -> str:
    """The command as it runs here: placeholders filled, no comment, no sudo, navrun by its name."""
    command = _without_comment(_filled(command))
    command = re.sub(r"^sudo ", "", command)
    return re.sub(r"^/opt/navrun/bin/navrun", "navrun", command)


def shortened(command: str) -> str:
    command = _plain(command)
    for applies, pattern, replacement in SHORTER:
        if re.search(applies, command):
            command = re.sub(pattern, replacement, command)
    if re.match(r"navrun --profile \S+", command) and not re.search(r"--frames|--duration|--set", command):
        command += " --frames 40"  # a drive of the simulated world runs to the end of its course
    if re.match(r"navrun faults( --fast)?$", command):
        command += " --only link-version"  # test_faults_command.py runs the fast subset in full
    if "--max-rate" in command:
        command += " --trial-duration 2 --duration 1"
    if command.startswith("navrun service install"):
        command += " --prefix root"
    if command.startswith("navrun bench-render"):
        command += " --frames 20"
    return command


def quoted_pattern(line: str) -> re.Pattern[str]:
    """A quoted output line, with its numbers, `...` and temporary names free."""
    pattern = re.escape(line)
    pattern = pattern.replace(re.escape("..."), ".*")
    pattern = re.sub(r"navrun\\-sim\\-\w+", r"navrun-sim-\\w+", pattern)
    pattern = re.sub(r"\d+(\\\.\d+)?", r"\\d+(?:\\.\\d+)?", pattern)
    return re.compile(pattern)


class Page:
    """One document worked through in its own folder; background commands live until its end."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.background: list[subprocess.Popen[str]] = []
        self.ports: list[str] = []  # what a background sim-controller printed: 'PTY <path>'
        shutil.copy(ROOT / "profiles/spherical.onnx", folder / "new.onnx")  # "a new model"
        shutil.copy(ROOT / "profiles/scooter.onnx", folder / "scooter-2.onnx")

    def run(self, step: Step) -> str:
        if step.kind == "python":
            return self._python(step)
        command = shortened(step.text)
        background = command.endswith("&")
        argv = shlex.split(command.rstrip("&"))
        argv[0] = NAVRUN if argv[0] == "navrun" else argv[0]
        where = f"{step.doc}:{step.line}: {command}"
        if background:
            proc = subprocess.Popen(argv, cwd=self.folder, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
            self.background.append(proc)
            assert proc.stdout is not None
            first = proc.stdout.readline().strip()
            self.ports.append(first.removeprefix("PTY "))
            return first
        result = subprocess.run(
            argv, cwd=self.folder, capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL
        )
        expected = EXIT.get(step.text, 0)
        assert result.returncode == expected, f"{where}: exit {result.returncode}\n{result.stderr[-3000:]}"
        return result.stdout + result.stderr

    def _python(self, step: Step) -> str:
        code = step.text
        for port in self.ports:  # the path the doc's sim-controller printed, for the one it names
            code = re.sub(r"/tmp/navrun-sim-\w+/tty", port, code)
        result = subprocess.run(
            [sys.executable, "-c", code], cwd=self.folder, capture_output=True, text=True, timeout=120
        )
        assert result.returncode == 0, f"{step.doc}:{step.line}: python exit {result.returncode}\n{result.stderr}"
        for part, printed in PRINTS.items():
            if part in code:
                assert result.stdout.startswith(printed), f"{step.doc}:{step.line}: printed {result.stdout!r}"
        return result.stdout

    def close(self) -> None:
        for proc in self.background:
            proc.send_signal(signal.SIGTERM)
            proc.wait(timeout=30)


def test_every_exception_and_shortening_still_applies_to_a_command_of_the_docs():
    """An exception or a shortening that no command needs any more would hide the next one."""
    commands = [s.text for doc in DOCS for s in steps_of(doc) if s.kind == "shell"]
    unused = [start for start in NOT_RUN if not any(_filled(c).startswith(start) for c in commands)]
    unused += [applies for applies, _, _ in SHORTER if not any(re.search(applies, _plain(c)) for c in commands)]
    unused += [placeholder for placeholder in FILLED if not any(placeholder in c for c in commands)]
    assert not unused
    assert sum(reason_not_run(c) is None for c in commands) >= 40  # the parser still finds the docs' commands


@pytest.mark.parametrize("doc", [doc for doc in DOCS if steps_of(doc)], ids=lambda doc: doc.name)
def test_the_commands_of_each_document_run_as_written(doc, tmp_path):
    page = Page(tmp_path)
    try:
        for step in steps_of(doc):
            if step.kind == "shell" and reason_not_run(step.text):
                continue
            if step.kind == "python" and "navrun-sim-" not in step.text:
                continue  # a fragment of an API, not a program
            output = page.run(step)
            for line in step.quoted:
                if line and line != "...":
                    assert quoted_pattern(line).search(output), f"{doc.name}:{step.line}: no {line!r} in\n{output}"
    finally:
        page.close()
