"""One hierarchy for the wire, mixed with built-ins so callers can catch either.

Configuration mistakes also derive from ValueError; the CLI maps those to exit 2 and the rest to exit 1.
"""


class BridgeError(Exception):
    """Root of every error raised by firmware_bridge."""


class FramingError(BridgeError, ValueError):
    """A frame that cannot be decoded: bad COBS, CRC, version, flags, id or length."""


class FaultSpecError(BridgeError, ValueError):
    """A --fault SPEC that does not parse."""


class LinkError(BridgeError, ConnectionError):
    """The serial link to the controller failed."""


class LinkTimeout(LinkError, TimeoutError):
    """The controller did not answer within the allowed time."""


class LinkClosed(LinkError):
    """The link was used after close()."""


class SimulatorError(BridgeError, RuntimeError):
    """The simulated controller could not be started or stopped cleanly."""


class FirmwareBuildError(BridgeError, RuntimeError):
    """The C firmware could not be compiled: no compiler here, or it refused the sources."""
