"""The link the loop drives through, whatever is at the other end: navrun's own motor controller
(link.MotorLink, on a serial port or `sim://`) or an autopilot (mavlink.link.MavlinkLink, on
`mavlink:`). The loop, the supervisor and the report use only what this Protocol names."""

import time
from collections.abc import Callable
from typing import Any, Protocol

from firmware_bridge.clock_sync import ClockSync
from firmware_bridge.link import DriveCommand, LinkConfig, LinkStats, MotorLink, Wire
from firmware_bridge.mavlink.url import is_mavlink_url, parse_mavlink_url
from firmware_bridge.protocol import ControllerState, EstopReason, Telemetry
from profiles import Profile


class ControllerLink(Protocol):
    config: LinkConfig
    stats: LinkStats

    @property
    def telemetry(self) -> Telemetry | None: ...
    @property
    def controller_state(self) -> ControllerState | None: ...
    @property
    def healthy(self) -> bool: ...
    @property
    def needs_arm(self) -> bool: ...
    @property
    def synced(self) -> bool: ...
    @property
    def clock_sync(self) -> ClockSync: ...
    @property
    def crc_errors(self) -> int: ...
    @property
    def wire(self) -> Wire | None: ...
    @property
    def last_sent_seq(self) -> int: ...
    @property
    def last_sent_ns(self) -> int: ...

    def open(self) -> Any: ...
    def close(self) -> None: ...
    def wait_for_controller(self, timeout_s: float = ..., sleep: Callable[[float], None] = ...) -> Telemetry: ...
    def send(self, command: DriveCommand) -> DriveCommand | None: ...
    def arm(self) -> None: ...
    def safe_stop(self, reason: EstopReason = ...) -> bool: ...
    def poll(self) -> Telemetry | None: ...
    def late_cause(self) -> str: ...

    def keep_output(self) -> None:
        """A lockstep world counts every byte written: never discard any (a no-op where none is)."""
        ...

    def counters(self) -> dict[str, int]: ...
    def vehicle_section(self) -> dict[str, Any] | None: ...


def check_link_url(url: str) -> None:
    """Raises ValueError, in one line, for a port URL no link could open; before anything is loaded."""
    if is_mavlink_url(url):
        parse_mavlink_url(url)


def link_for(profile: Profile, url: str, clock: Callable[[], int] = time.monotonic_ns) -> ControllerLink:
    """The link for a port URL. Raises ValueError, in one line, for a MAVLink URL that is malformed or
    needs the `mavlink` extra."""
    config = LinkConfig.from_profile(profile, url)
    if not is_mavlink_url(url):
        return MotorLink(config, clock=clock)
    check_link_url(url)
    try:
        from firmware_bridge.mavlink.link import MavlinkLink
    except ImportError as exc:
        raise ValueError(f"--port {url}: needs {exc.name}; install it with: pip install 'navrun[mavlink]'") from None
    return MavlinkLink(config, profile.plant, clock=clock)
