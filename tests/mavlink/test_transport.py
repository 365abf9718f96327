"""The sockets under a MAVLink link, behind the calls PortIO makes: they never block the loop."""

import socket
import time
from typing import Any

import pytest
import serial

from firmware_bridge.mavlink.transport import open_port
from firmware_bridge.mavlink.url import parse_mavlink_url


def read_within(port: Any, seconds: float = 2.0) -> bytes:
    """What arrives within seconds: the reads themselves never wait."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        data: bytes = port.read(4096)
        if data:
            return data
        time.sleep(0.001)
    return b""


def test_udpin_answers_whoever_sent_to_it_last():
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    free = probe.getsockname()[1]
    probe.close()
    port = open_port(parse_mavlink_url(f"mavlink:udpin:127.0.0.1:{free}"), 0.002)
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.settimeout(1.0)
    try:
        assert port.read(4096) == b""  # nothing yet, and no wait
        port.write(b"lost")  # nobody has sent to it: nobody to answer
        vehicle.sendto(b"heartbeat", ("127.0.0.1", free))
        assert read_within(port) == b"heartbeat"
        port.write(b"target")
        assert vehicle.recvfrom(64)[0] == b"target"
    finally:
        port.close()
        vehicle.close()


def test_udpout_sends_to_its_address_and_a_closed_one_is_no_error():
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", 0))
    listener.settimeout(1.0)
    address = listener.getsockname()
    port = open_port(parse_mavlink_url(f"mavlink:udpout:127.0.0.1:{address[1]}"), 0.002)
    try:
        port.write(b"target")
        assert listener.recvfrom(64)[0] == b"target"
        listener.close()  # nobody listens now: the ICMP error comes back on the next read or write
        port.write(b"target")
        assert port.read(4096) == b""
        port.write(b"target")
    finally:
        port.close()


def test_a_tcp_peer_that_closes_is_a_lost_port():
    server = socket.create_server(("127.0.0.1", 0))
    port = open_port(parse_mavlink_url(f"mavlink:tcp:127.0.0.1:{server.getsockname()[1]}"), 0.002)
    peer, _ = server.accept()
    peer.sendall(b"telemetry")
    assert read_within(port) == b"telemetry"
    peer.close()
    server.close()
    with pytest.raises(serial.SerialException, match="closed the TCP connection"):
        read_within(port)
    port.close()


def test_nobody_listening_on_tcp_is_an_os_error_at_once():
    server = socket.create_server(("127.0.0.1", 0))
    free = server.getsockname()[1]
    server.close()
    with pytest.raises(ConnectionRefusedError):
        open_port(parse_mavlink_url(f"mavlink:tcp:127.0.0.1:{free}"), 0.002)
