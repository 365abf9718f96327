"""Where --web and --live listen: [HOST:]PORT, localhost unless a host is named."""

import ipaddress


def parse_address(spec: str, option: str) -> tuple[str, int]:
    """[HOST:]PORT; port 0 takes a free one. ValueError in one line for anything else."""
    host, _, port = spec.rpartition(":")
    host = host.strip("[]") or "127.0.0.1"
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"{option} {spec}: not [HOST:]PORT (8080, 0.0.0.0:8080)")
    return host, int(port)


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
