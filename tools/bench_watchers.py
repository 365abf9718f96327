"""The cost of being watched: `navrun bench` alone, and with the page open in Chromium and a Foxglove
client subscribed to every channel of --live, side by side in alternating rounds.

    python tools/bench_watchers.py --profile spherical --duration 60 --rounds 2

Prints, per variant, the deadline misses and the end-to-end and from-release latencies pooled
over its rounds (medians of the rounds' percentiles), and what the watchers received. Needs
Debian's chromium and chromium-driver, and the web and foxglove extras. Judges nothing: the
numbers are for docs/own-robot.md.
"""

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

NAVRUN = str(Path(sys.executable).with_name("navrun"))
URLS = {"web": re.compile(r"web page: (http://\S+)"), "live": re.compile(r"Foxglove live: (ws://\S+)")}


class FoxgloveClient:
    """Subscribes to every channel and counts the messages, on a thread of its own."""

    def __init__(self, url: str) -> None:
        from websockets.sync.client import connect

        self.messages = 0
        self._connection = connect(url, subprotocols=["foxglove.sdk.v1"])
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        from websockets.exceptions import ConnectionClosed

        subscribed: set[int] = set()
        try:
            for data in self._connection:
                if isinstance(data, bytes):
                    self.messages += data[0] == 0x01  # a message on a subscription
                    continue
                message = json.loads(data)
                if message.get("op") == "advertise":
                    fresh = [c["id"] for c in message["channels"] if c["id"] not in subscribed]
                    subscribed.update(fresh)
                    subscriptions = [{"id": cid, "channelId": cid} for cid in fresh]
                    self._connection.send(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
        except ConnectionClosed:
            return

    def close(self) -> None:
        self._connection.close()


def browser() -> Any:
    os.environ.setdefault("SE_OFFLINE", "true")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = "/usr/bin/chromium"
    for argument in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu"):
        options.add_argument(argument)
    return webdriver.Chrome(options=options, service=Service("/usr/bin/chromedriver"))


def run(profile: str, duration: float, watched: bool, folder: Path) -> dict[str, Any]:
    report = folder / f"{'watched' if watched else 'alone'}-{time.monotonic_ns()}.json"
    command = [NAVRUN, "bench", "--profile", profile, "--duration", str(duration), "--quiet", "--report", str(report)]
    if watched:
        command += ["--web", "0", "--live", "0"]
    process = subprocess.Popen(command, stderr=subprocess.PIPE, text=True)
    assert process.stderr is not None
    urls: dict[str, str] = {}
    chromium = fox = None
    if watched:
        for line in process.stderr:
            for name, pattern in URLS.items():
                match = pattern.search(line)
                if match:
                    urls[name] = match.group(1)
            if len(urls) == 2:
                break
        chromium = browser()
        chromium.get(urls["web"])
        fox = FoxgloveClient(urls["live"])
    _, stderr = process.communicate(timeout=duration + 120)
    frames_drawn = 0
    if chromium is not None:
        frames_drawn = int(chromium.execute_script("return document.body.dataset.frames || 0"))
        chromium.quit()
    if fox is not None:
        fox.close()
    if process.returncode != 0:
        raise SystemExit(f"navrun bench failed: {stderr}")
    result = json.loads(report.read_text())
    result["frames_drawn"] = frames_drawn
    result["foxglove_messages"] = 0 if fox is None else fox.messages
    return result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--profile", default="spherical")
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    results: dict[bool, list[dict[str, Any]]] = {False: [], True: []}
    with tempfile.TemporaryDirectory() as folder:
        for round_ in range(args.rounds):
            for watched in (False, True) if round_ % 2 == 0 else (True, False):
                print(f"round {round_ + 1}: {'watched' if watched else 'alone'} ...", file=sys.stderr)
                results[watched].append(run(args.profile, args.duration, watched, Path(folder)))
    print(f"{args.profile}, {args.rounds} rounds of {args.duration:g} s each, alternating")
    columns = ["deadline misses", "e2e p50 ms", "e2e p99 ms", "from release p99 ms", "page frames", "Foxglove msgs"]
    print(" | ".join(["variant", *columns]))
    for watched, runs in results.items():
        latency = [r["latency_ms"] for r in runs]
        print(
            " | ".join(
                [
                    "page + Foxglove" if watched else "alone",
                    "+".join(str(r["deadline_misses"]) for r in runs),
                    f"{statistics.median(lat['end_to_end']['p50'] for lat in latency):.3f}",
                    f"{statistics.median(lat['end_to_end']['p99'] for lat in latency):.3f}",
                    f"{statistics.median(lat['from_release']['p99'] for lat in latency):.3f}",
                    "+".join(str(r["frames_drawn"]) for r in runs),
                    "+".join(str(r["foxglove_messages"]) for r in runs),
                ]
            )
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
