"""navrun with --web against the simulated world, and a real Chromium to open its page."""

import os
import re
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

NAVRUN = str(Path(sys.executable).with_name("navrun"))
TOKEN = "test-token-0123456789"
URL_LINE = re.compile(r"web page: (http://\S+)")


@dataclass
class Served:
    process: subprocess.Popen[str]
    url: str  # as navrun printed it, with its token if it needs one
    report: Path

    @property
    def base(self) -> str:
        return self.url.split("?")[0]

    def finish(self, timeout: float = 60) -> str:
        """Waits for the run's end; its stderr."""
        _, stderr = self.process.communicate(timeout=timeout)
        assert self.process.returncode == 0, stderr
        return stderr


def serve(tmp_path: Path, *args: str, command: tuple[str, ...] = ("teleop",)) -> Served:
    """navrun with --web on a free port; returns once it has printed where."""
    report = tmp_path / "run.json"
    env = {**os.environ, "NAVRUN_WEB_TOKEN": TOKEN}
    process = subprocess.Popen(
        [NAVRUN, *command, "--sim", "--quiet", "--report", str(report), *args],
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    assert process.stderr is not None
    deadline = time.monotonic() + 60
    seen = []
    while time.monotonic() < deadline:
        line = process.stderr.readline()
        if not line:
            break
        seen.append(line)
        match = URL_LINE.search(line)
        if match:
            return Served(process, match.group(1), report)
    process.kill()
    raise AssertionError(f"navrun printed no page address: {''.join(seen)}")


@pytest.fixture
def chromium() -> Iterator[object]:
    browser, driver = shutil.which("chromium"), shutil.which("chromedriver")
    if browser is None or driver is None:
        pytest.skip("Debian's chromium and chromium-driver are not installed (.ci/run installs them)")
    os.environ.setdefault("SE_OFFLINE", "true")  # Selenium must not look for a driver online
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = browser
    for argument in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu"):
        options.add_argument(argument)
    session = webdriver.Chrome(options=options, service=Service(driver))
    try:
        yield session
    finally:
        session.quit()
