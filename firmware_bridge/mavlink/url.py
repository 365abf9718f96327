"""`--port mavlink:...`: the link's URL, spelled as pymavlink spells its devices."""

from dataclasses import dataclass
from urllib.parse import parse_qs

SCHEME = "mavlink:"
NETWORK_KINDS = ("tcp", "udpin", "udpout")
DEFAULT_BAUD = 57600  # ArduPilot's SERIALn_BAUD default on its TELEM ports
USAGE = "mavlink:tcp:HOST:PORT, mavlink:udpin:HOST:PORT, mavlink:udpout:HOST:PORT or mavlink:/dev/PORT?baud=N"


@dataclass(frozen=True)
class MavlinkEndpoint:
    kind: str  # "serial", or one of NETWORK_KINDS
    address: str  # a serial port's path, or HOST:PORT
    baud: int  # a serial port's; unused on the network

    @property
    def host_port(self) -> tuple[str, int]:
        host, _, port = self.address.rpartition(":")
        return host, int(port)


def is_mavlink_url(url: str) -> bool:
    return url.startswith(SCHEME)


def parse_mavlink_url(url: str) -> MavlinkEndpoint:
    """Raises ValueError, in one line that says what is wrong, for a URL pymavlink could not open."""
    rest = url[len(SCHEME) :]
    if rest.startswith("/"):
        path, _, query = rest.partition("?")
        options = parse_qs(query, keep_blank_values=True)
        unknown = sorted(set(options) - {"baud"})
        if unknown or any(len(values) != 1 for values in options.values()):
            raise ValueError(f"--port {url}: the only option of a serial MAVLink port is baud=N")
        baud_text = options.get("baud", [str(DEFAULT_BAUD)])[0]
        if not baud_text.isdigit() or int(baud_text) <= 0:
            raise ValueError(f"--port {url}: baud must be a positive integer, not {baud_text!r}")
        return MavlinkEndpoint("serial", path, int(baud_text))
    kind, _, address = rest.partition(":")
    host, _, port = address.rpartition(":")
    if kind not in NETWORK_KINDS or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--port {url}: not a MAVLink port; use {USAGE}")
    return MavlinkEndpoint(kind, f"{host}:{port}", DEFAULT_BAUD)
