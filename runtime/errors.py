"""The runtime's errors, mixed with built-ins. Configuration mistakes derive from ValueError (exit 2)."""


class NavError(Exception):
    """Root of every error raised by runtime."""


class ContractError(NavError, ValueError):
    """A model contract that is missing, malformed, or does not match the profile."""


class CameraError(NavError, RuntimeError):
    """A camera that cannot be opened or stops delivering."""


class ModelError(NavError, ValueError):
    """A model file that cannot be loaded: missing, not ONNX, or not the shape its contract says."""
