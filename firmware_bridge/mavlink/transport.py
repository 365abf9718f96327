"""The port under a MAVLink link: a serial port through pyserial, or a TCP or UDP socket behind the
same few calls, so that port_io.PortIO reads and writes all of them alike and never blocks the loop."""

import contextlib
import socket
from typing import Any

import serial

from firmware_bridge.mavlink.url import MavlinkEndpoint

CONNECT_TIMEOUT_S = 0.05  # a TCP connect blocks the loop at most this long; loopback and a LAN take < 1 ms
DATAGRAM_MAX = 65535


class SocketPort:
    """A connected TCP stream, or a UDP socket: `udpin` answers whoever sent to it last (a
    vehicle or a router sending to navrun), `udpout` sends to its address."""

    def __init__(self, sock: socket.socket, stream: bool, peer: tuple[str, int] | None) -> None:
        sock.setblocking(False)
        self._sock = sock
        self._stream = stream
        self._peer = peer

    def read(self, size: int) -> bytes:
        try:
            if self._stream:
                data = self._sock.recv(size)
                if not data:
                    raise serial.SerialException("the vehicle closed the TCP connection")
                return data
            data, sender = self._sock.recvfrom(DATAGRAM_MAX)
        except (BlockingIOError, InterruptedError):
            return b""
        except ConnectionRefusedError:  # a udpout datagram's ICMP error: nobody listens there yet
            return b""
        self._peer = sender
        return data

    def write(self, data: bytes) -> None:
        try:
            if self._stream:
                sent = self._sock.send(data)
                if sent < len(data):
                    raise serial.SerialTimeoutException("the TCP send buffer is full: the vehicle is not reading")
            elif self._peer is not None:  # udpin before anyone has sent to it: nobody to send to
                self._sock.sendto(data, self._peer)
        except BlockingIOError:
            raise serial.SerialTimeoutException("the TCP send buffer is full: the vehicle is not reading") from None
        except ConnectionRefusedError:
            return

    def reset_input_buffer(self) -> None:
        with contextlib.suppress(serial.SerialException):
            while self.read(DATAGRAM_MAX):
                pass

    def reset_output_buffer(self) -> None:
        """A socket's sent bytes are the kernel's; nothing to discard."""

    def close(self) -> None:
        self._sock.close()


def open_port(endpoint: MavlinkEndpoint, write_timeout_s: float) -> Any:
    """An open port for the endpoint; raises OSError or SerialException if it cannot be opened."""
    if endpoint.kind == "serial":
        return serial.serial_for_url(endpoint.address, baudrate=endpoint.baud, timeout=0, write_timeout=write_timeout_s)
    address = endpoint.host_port
    if endpoint.kind == "tcp":
        sock = socket.create_connection(address, timeout=CONNECT_TIMEOUT_S)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        return SocketPort(sock, stream=True, peer=None)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    if endpoint.kind == "udpin":
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(address)
        return SocketPort(sock, stream=False, peer=None)
    sock.connect(address)
    return SocketPort(sock, stream=False, peer=address)
