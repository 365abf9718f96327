"""How fast an ArduPilot Rover stops when navrun dies or its link is cut: trials against ArduPilot's own
firmware (SITL), with navrun's guard script on the vehicle (docs/mavlink.md).

Each trial starts navrun driving the rover (a synthetic camera: what it steers does not matter
here), waits until the rover is steady at the profile's speed, then SIGKILLs navrun, or cuts the
link: a relay between navrun and the vehicle stops passing bytes either way, as a severed wire
would, without closing anything. A ground station on the vehicle's second port watches what the
vehicle does. Per trial:

- stop_ms: from navrun's last target arriving to the vehicle switching to its stop mode, as the guard
  measures it on the vehicle's clock and says in its STATUSTEXT;
- rest_s: from the kill or cut to the rover's speed under 0.05 m/s, and coast_m, the distance it
  covered meanwhile.

    python tools/mavlink_stop_trials.py --sitl ../shared/sitl --kills 20 --cuts 20
"""

import argparse
import json
import math
import re
import signal
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from firmware_bridge.mavlink.sitl import GroundStation, Sitl, sitl_folder
from profiles import load_profile

NAVRUN = str(Path(sys.executable).with_name("navrun"))
GUARD_LINE = re.compile(r"navrun guard: no target for (\d+) ms, (\w+)")
MODE_GUIDED = 15
REST_MPS = 0.05
STEADY = 0.03  # within this fraction of the profile's speed


class Relay:
    """A TCP relay between navrun and the vehicle that can go silent both ways, like a cut wire."""

    def __init__(self, upstream: tuple[str, int]) -> None:
        self.upstream = upstream
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.cut = threading.Event()
        self._open: list[socket.socket] = []
        threading.Thread(target=self._serve, daemon=True).start()

    def reset(self) -> None:
        """Ends the relayed connections, so that the vehicle's port is free for the next client."""
        for sock in self._open:
            sock.close()
        self._open.clear()
        self.cut.clear()

    def _serve(self) -> None:
        while True:
            client, _ = self.server.accept()
            vehicle = socket.create_connection(self.upstream)
            self._open += [client, vehicle]
            for a, b in ((client, vehicle), (vehicle, client)):
                threading.Thread(target=self._pump, args=(a, b), daemon=True).start()

    def _pump(self, source: socket.socket, sink: socket.socket) -> None:
        try:
            while data := source.recv(4096):
                if not self.cut.is_set():
                    sink.sendall(data)
        except OSError:
            pass


def guard_stop(station: GroundStation) -> tuple[int, str] | None:
    """The guard's own measure of its stop, and the mode it stopped in, from its STATUSTEXT."""
    for text in reversed(station.texts):
        if match := GUARD_LINE.search(text):
            return int(match.group(1)), match.group(2)
    return None


def trial(kind: str, profile: str, sitl: Sitl, station: GroundStation, relay: Relay) -> dict[str, Any]:
    speed = load_profile(profile).actuation.speed_mps
    url = f"mavlink:tcp:127.0.0.1:{relay.port}" if kind == "cut" else sitl.url
    station.texts.clear()
    command = [NAVRUN, "--profile", profile, "--camera", "synthetic://", "--port", url, "--duration", "60", "--quiet"]
    run = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        at_speed = station.wait_for(lambda: station.mode == MODE_GUIDED and station.speed >= 0.8 * speed, timeout=30)
        if not at_speed:
            raise RuntimeError(
                f"navrun did not get the rover to speed: {run.stderr.read().decode() if run.poll() else ''}"
            )
        # Past the speed controller's overshoot (about 25 % on this rover): trials from one speed.
        steady = station.wait_for(lambda: abs(station.speed - speed) < STEADY * speed, timeout=10)
        if not steady:
            raise RuntimeError(f"the rover did not settle at {speed} m/s (at {station.speed:.2f})")
        station.pump(0.5)
        start, speed_then = station.position, station.speed
        event = time.monotonic()
        if kind == "kill":
            run.send_signal(signal.SIGKILL)
        else:
            relay.cut.set()
        station.wait_for(lambda: guard_stop(station) is not None and station.speed < REST_MPS, timeout=15)
        rest_s = time.monotonic() - event
    finally:
        run.kill()
        run.wait()
        relay.reset()
    stopped = guard_stop(station)
    if stopped is None:
        raise RuntimeError(f"{kind}: the guard never stopped the rover")
    stop_ms, stop_mode = stopped
    coast = math.dist(start, station.position)
    # Ready for the next trial: disarmed, so that a new navrun may arm it.
    station.disarm()
    station.wait_for(lambda: not station.armed, timeout=5)
    return {
        "kind": kind,
        "stop_ms": stop_ms,
        "stop_mode": stop_mode,
        "speed_mps": round(speed_then, 2),
        "rest_s": round(rest_s, 3),
        "coast_m": round(coast, 3),
    }


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    def spread(key: str) -> dict[str, float]:
        values = [row[key] for row in rows]
        return {"p50": round(statistics.median(values), 3), "max": max(values)}

    return {"trials": len(rows), "stop_ms": spread("stop_ms"), "rest_s": spread("rest_s"), "coast_m": spread("coast_m")}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sitl", type=Path, default=Path("../shared/sitl"), help="folder with ardurover")
    parser.add_argument("--profile", default="scooter")
    parser.add_argument("--kills", type=int, default=20)
    parser.add_argument("--cuts", type=int, default=20)
    parser.add_argument("--json", type=Path, help="write every trial here")
    options = parser.parse_args()
    folder = sitl_folder(options.sitl)
    if folder is None:
        print(f"mavlink_stop_trials: no ardurover in {options.sitl}", file=sys.stderr)
        return 2
    sitl = Sitl(folder, instance=120).start()  # clear of the tests: they take 1 to 100
    try:
        station = GroundStation(sitl.operator_address)
        relay = Relay(("127.0.0.1", sitl.port))
        rows = []
        for kind, count in (("kill", options.kills), ("cut", options.cuts)):
            for number in range(count):
                row = trial(kind, options.profile, sitl, station, relay)
                rows.append(row)
                print(
                    f"{kind} {number + 1}/{count}: stop {row['stop_ms']} ms ({row['stop_mode']}), "
                    f"at rest {row['rest_s']:.2f} s after, coasted {row['coast_m']:.2f} m from {row['speed_mps']} m/s",
                    flush=True,
                )
    finally:
        sitl.stop()
    table = {
        kind: summary([row for row in rows if row["kind"] == kind])
        for kind in ("kill", "cut")
        if any(row["kind"] == kind for row in rows)
    }
    print(json.dumps({"profile": options.profile, **table}, indent=2))
    if options.json:
        options.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
