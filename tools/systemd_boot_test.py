"""navrun as a service under a real systemd: a Debian bookworm root booted with systemd-nspawn.

    sudo python3 tools/systemd_boot_test.py prepare   # debootstrap, wheels, the venv (about 2 min)
    sudo python3 tools/systemd_boot_test.py check     # boot it and check the service (about 1 min)

`prepare` builds the root with debootstrap (it reaches Debian's archive), builds navrun's wheel and
its dependencies' from this checkout, installs them into /opt/navrun inside, and adds the navrun
account. `check` boots the root (systemd 252 as PID 1), writes the unit of `navrun service unit
--profile scooter --port sim://` (the simulated world and controller), and checks what docs/deploy.md
promises: READY before "running", watchdog pings for 20 s with no restart, a unit-wide SIGUSR1
that rewrites the report and leaves the children alive, a SIGSTOP that the watchdog restarts, a
`systemctl stop` that stops safely and exits 0, and `systemd-analyze security` at 3.0 or under.
It prints what it measured, and exits 1 if a check fails. Standard library only: it runs as root
on the host, outside any venv.
"""

import argparse
import contextlib
import itertools
import json
import re
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DIR = Path("/var/tmp/navrun-boot-test")
MIRROR = "http://deb.debian.org/debian"
PACKAGES = "systemd,systemd-sysv,dbus,python3,python3-venv,python3-pip,procps,udev"
UNIT = "navrun-scooter.service"
REPORT = "/var/lib/navrun/scooter-report.json"
SECURITY_TARGET = 3.0
WATCHDOG_WATCH_S = 20


def say(text: str) -> None:
    print(f"boot test: {text}", flush=True)


def prepare(folder: Path) -> None:
    root = folder / "root"
    if root.exists():
        shutil.rmtree(root)
    folder.mkdir(parents=True, exist_ok=True)
    began = time.monotonic()
    say(f"debootstrap bookworm into {root}")
    subprocess.run(
        ["debootstrap", "--variant=minbase", f"--include={PACKAGES}", "bookworm", str(root), MIRROR],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    say(f"root built in {time.monotonic() - began:.0f} s; building navrun's wheels")
    wheels = root / "opt/wheels"
    # The root's Python is bookworm's 3.11, as the host's: the host's wheels install there.
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--wheel-dir", str(wheels), str(ROOT)], check=True)
    say("installing navrun into /opt/navrun inside the root")
    inside = (
        "python3 -m venv /opt/navrun"
        " && /opt/navrun/bin/pip install --quiet --no-index --find-links /opt/wheels navrun"
        " && useradd --system --no-create-home --groups dialout,video navrun"
    )
    subprocess.run(["chroot", str(root), "/bin/sh", "-c", inside], check=True)
    (folder / "prepared").write_text(f"{time.monotonic() - began:.0f}\n")
    say(f"prepared in {time.monotonic() - began:.0f} s")


class Container:
    """The booted root; run() executes a command inside, in its namespaces."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.process: subprocess.Popen[bytes] | None = None
        self.leader = 0

    @contextlib.contextmanager
    def booted(self) -> Iterator["Container"]:
        # --register=no: no machined here; --keep-unit: no scope of its own (plain -b fails here
        # with "Failed to open system bus").
        command = ["systemd-nspawn", "--register=no", "--keep-unit", "-b", "-D", str(self.root), "--console=passive"]
        self.process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            self.leader = _wait_for(lambda: _child_of(self.process.pid), 30, "the container's PID 1")
            state = _wait_for(self._booted, 60, "the container to boot")
            say(f"booted: systemd is {state}")
            yield self
        finally:
            with contextlib.suppress(subprocess.SubprocessError, OSError):
                self.run("systemctl", "poweroff", check=False)
            try:
                self.process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()

    def _booted(self) -> str | None:
        result = self.run("systemctl", "is-system-running", check=False)
        state = result.stdout.strip()
        return state if state in ("running", "degraded") else None

    def run(self, *argv: str, check: bool = True) -> subprocess.CompletedProcess[str]:
        command = ["nsenter", "-t", str(self.leader), "-m", "-u", "-i", "-n", "-p", "--", *argv]
        return subprocess.run(command, capture_output=True, text=True, timeout=120, check=check)

    def show(self, *properties: str) -> dict[str, str]:
        result = self.run("systemctl", "show", UNIT, *(f"--property={p}" for p in properties))
        return dict(line.partition("=")[::2] for line in result.stdout.splitlines())

    def journal(self) -> str:
        return self.run("journalctl", "-u", UNIT, "--no-pager", "-o", "short-monotonic").stdout

    def report(self) -> dict:
        return json.loads((self.root / REPORT.lstrip("/")).read_text())


def _child_of(pid: int) -> int | None:
    result = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True)
    return int(result.stdout.split()[0]) if result.stdout.split() else None


def _wait_for(probe: Callable[[], object], timeout_s: float, what: str) -> object:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        found = probe()
        if found:
            return found
        time.sleep(0.1)
    raise TimeoutError(f"no {what} within {timeout_s:g} s")


class Checks:
    def __init__(self) -> None:
        self.failed: list[str] = []
        self.measured: list[str] = []

    def check(self, name: str, ok: bool, detail: str = "") -> None:
        say(f"{'ok  ' if ok else 'FAIL'} {name}{f': {detail}' if detail else ''}")
        if not ok:
            self.failed.append(name)

    def measure(self, text: str) -> None:
        say(f"measured: {text}")
        self.measured.append(text)


def check(folder: Path) -> int:
    root = folder / "root"
    if not (folder / "prepared").exists():
        say(f"{folder} is not prepared: run `{sys.argv[0]} prepare` first")
        return 2
    checks = Checks()
    with Container(root).booted() as box:
        unit = box.run("/opt/navrun/bin/navrun", "service", "unit", "--profile", "scooter", "--port", "sim://")
        (root / "etc/systemd/system" / UNIT).write_text(unit.stdout)
        box.run("systemctl", "daemon-reload")
        security = box.run("systemd-analyze", "security", "--no-pager", UNIT).stdout
        score = float(re.search(r"Overall exposure level for \S+: ([0-9.]+)", security)[1])
        checks.check("systemd-analyze security", score <= SECURITY_TARGET, f"{score} (target {SECURITY_TARGET})")
        _start(box, checks)
        _watchdog(box, checks)
        _report_on_sigusr1(box, checks)
        _restart_on_sigstop(box, checks)
        _stop(box, checks)
    say("what a container cannot show: DevicePolicy= is not enforced, LimitRTPRIO is capped at 0, no udev")
    say(f"{len(checks.failed)} checks failed" if checks.failed else "all checks passed")
    return 1 if checks.failed else 0


def _start(box: Container, checks: Checks) -> None:
    box.run("systemctl", "start", "--no-block", UNIT)
    states = []
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and (not states or states[-1] != "active"):
        state = box.show("ActiveState")["ActiveState"]
        if not states or states[-1] != state:
            states.append(state)
        time.sleep(0.02)
    shown = box.show("ExecMainStartTimestampMonotonic", "ActiveEnterTimestampMonotonic", "StatusText")
    ready_s = (int(shown["ActiveEnterTimestampMonotonic"]) - int(shown["ExecMainStartTimestampMonotonic"])) / 1e6
    checks.check("activating until READY=1, then active", states[-2:] == ["activating", "active"], " → ".join(states))
    checks.check("READY's status", shown["StatusText"].startswith("driving scooter"), shown["StatusText"])
    checks.measure(f"READY {ready_s:.2f} s after exec")


def _watchdog(box: Container, checks: Checks) -> None:
    pings = []
    began = time.monotonic()
    while time.monotonic() - began < WATCHDOG_WATCH_S:
        stamp = int(box.show("WatchdogTimestampMonotonic")["WatchdogTimestampMonotonic"])
        if not pings or pings[-1] != stamp:
            pings.append(stamp)
        time.sleep(0.1)
    gaps = [(b - a) / 1e6 for a, b in itertools.pairwise(pings[1:])]  # the first: the stamp before the watch
    shown = box.show("NRestarts", "ActiveState", "StatusText")
    checks.check(
        f"watchdog pings for {WATCHDOG_WATCH_S} s, no restart",
        shown["NRestarts"] == "0" and shown["ActiveState"] == "active" and len(pings) >= WATCHDOG_WATCH_S - 2,
        f"{len(pings)} pings, restarts {shown['NRestarts']}, status {shown['StatusText']!r}",
    )
    if gaps:
        checks.measure(f"watchdog pings every {min(gaps):.2f}..{max(gaps):.2f} s")


def _family(box: Container) -> tuple[int, list[int]]:
    main = int(box.show("MainPID")["MainPID"])
    children = box.run("pgrep", "-P", str(main), check=False).stdout.split()
    return main, sorted(int(pid) for pid in children)


def _report_on_sigusr1(box: Container, checks: Checks) -> None:
    before = _family(box)
    report = box.root / REPORT.lstrip("/")
    mtime = report.stat().st_mtime_ns if report.exists() else 0
    sent = time.monotonic()
    box.run("systemctl", "kill", "-s", "SIGUSR1", UNIT)  # every process of the unit, as docs/deploy.md says
    with contextlib.suppress(TimeoutError):
        _wait_for(lambda: report.exists() and report.stat().st_mtime_ns != mtime, 10, "rewritten report")
    took = time.monotonic() - sent
    time.sleep(1.0)  # a child killed by the signal would be gone by now
    after = _family(box)
    checks.check("a unit-wide SIGUSR1 rewrites the report", report.exists() and report.stat().st_mtime_ns != mtime)
    alive = before == after and bool(before[1])
    checks.check("... and leaves navrun and its children alive", alive, f"{before} → {after}")
    checks.check("... with the summary line in the journal", "so far, scooter:" in box.journal())
    checks.measure(f"report rewritten {took * 1e3:.0f} ms after the signal")
    latency = box.report()["latency_ms"]["end_to_end"]
    checks.measure(f"first run after boot: e2e p50 {latency['p50']} ms, p99 {latency['p99']} ms")
    checks.measure(f"realtime in effect: {box.report()['realtime']}")


def _restart_on_sigstop(box: Container, checks: Checks) -> None:
    first_main, _ = _family(box)
    stopped = time.monotonic()
    box.run("systemctl", "kill", "-s", "SIGSTOP", "--kill-who=main", UNIT)

    def restarted() -> bool:
        shown = box.show("NRestarts", "ActiveState", "MainPID")
        return shown["NRestarts"] == "1" and shown["ActiveState"] == "active" and shown["MainPID"] != str(first_main)

    with contextlib.suppress(TimeoutError):
        _wait_for(restarted, 30, "restart")
    took = time.monotonic() - stopped
    journal = box.journal()
    checks.check("SIGSTOP → watchdog timeout → restart → READY again", restarted(), f"after {took:.1f} s")
    checks.check("... said in the journal", "Watchdog timeout" in journal)
    checks.measure(f"SIGSTOP to READY again: {took:.1f} s")


def _stop(box: Container, checks: Checks) -> None:
    time.sleep(3.0)  # driving again
    began = time.monotonic()
    box.run("systemctl", "stop", UNIT)
    took = time.monotonic() - began
    shown = box.show("ExecMainStatus", "Result")
    transitions = box.report()["supervisor"]["transitions"]
    checks.check("systemctl stop exits 0", (shown["ExecMainStatus"], shown["Result"]) == ("0", "success"), str(shown))
    checks.check("... after the safe stop", transitions[-1] == ["STOPPED", "shutdown requested"], str(transitions[-1]))
    checks.measure(f"systemctl stop took {took * 1e3:.0f} ms")
    latency = box.report()["latency_ms"]["end_to_end"]
    checks.measure(f"the run after the restart: e2e p50 {latency['p50']} ms, p99 {latency['p99']} ms")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("step", choices=("prepare", "check"))
    parser.add_argument("--dir", type=Path, default=DEFAULT_DIR, help=f"where the root lives (default {DEFAULT_DIR})")
    args = parser.parse_args()
    for tool in ("debootstrap", "systemd-nspawn", "nsenter", "chroot"):
        if shutil.which(tool) is None:
            say(f"{tool} is not installed (Debian: debootstrap, systemd-container, util-linux, coreutils)")
            return 2
    if args.step == "prepare":
        prepare(args.dir)
        return 0
    return check(args.dir)


if __name__ == "__main__":
    sys.exit(main())
