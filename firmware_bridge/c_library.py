"""The C firmware library (firmware_bridge/firmware/), compiled on first use and loaded with ctypes.

It is built with the flags a firmware project would use, -Werror included, into a cache folder
named by a hash of the sources, the compiler and the flags, so an edited source is never run stale
and concurrent processes never load a half-written library. The host programs beside it (the
vector check, the fuzz targets) are built the same way.
"""

import ctypes
import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path

from firmware_bridge.errors import FirmwareBuildError

SOURCE_DIR = Path(__file__).resolve().parent / "firmware"
SOURCES = ("nav_frame.c", "nav_protocol.c", "nav_controller.c")
STRICT_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic")
COMPILERS = ("cc", "gcc", "clang")


def find_compiler() -> str:
    """$CC, or the first of cc, gcc and clang on PATH."""
    chosen = os.environ.get("CC")
    if chosen:
        if shutil.which(chosen):
            return chosen
        raise FirmwareBuildError(f"the C firmware needs a C compiler, and CC={chosen} is not on PATH")
    for name in COMPILERS:
        if shutil.which(name):
            return name
    raise FirmwareBuildError(
        f"the C firmware needs a C compiler and found none of {', '.join(COMPILERS)}: install gcc (apt-get install gcc)"
    )


def cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "navrun" / "firmware"


def build(compiler: str | None = None, out_dir: Path | None = None) -> Path:
    """Compiles the library into a shared object and returns its path; reuses an identical build."""
    return build_program("libnavfw", SOURCES, ("-O2", "-fPIC", "-shared"), compiler, out_dir, suffix=".so")


def build_program(
    name: str,
    sources: Sequence[str],
    flags: Sequence[str],
    compiler: str | None = None,
    out_dir: Path | None = None,
    suffix: str = "",
) -> Path:
    """Compiles sources (relative to SOURCE_DIR) with the strict flags and these; returns the output.

    The output's name carries a hash of every source and header, the compiler and the flags.
    """
    compiler = compiler or find_compiler()
    digest = hashlib.sha256("\0".join([compiler, *flags, *sources]).encode())
    for path in sorted(SOURCE_DIR.rglob("*.[ch]")):
        digest.update(path.relative_to(SOURCE_DIR).as_posix().encode() + path.read_bytes())
    out_dir = out_dir or cache_dir()
    target = out_dir / f"{name}-{digest.hexdigest()[:16]}{suffix}"
    if target.exists():
        return target
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(dir=out_dir, suffix=".part", delete=False) as part:
        partial = Path(part.name)
    try:
        built = subprocess.run(
            [compiler, *STRICT_FLAGS, *flags, "-o", str(partial), *(str(SOURCE_DIR / s) for s in sources)],
            capture_output=True,
            text=True,
            check=False,
        )
        if built.returncode != 0:
            first = built.stderr.strip().splitlines()[:1] or [f"exit status {built.returncode}"]
            raise FirmwareBuildError(f"{compiler} could not build {name}: {first[0]}")
        partial.replace(target)  # atomic: another process sees the whole output or none
    finally:
        partial.unlink(missing_ok=True)
    return target


@functools.cache
def load() -> ctypes.CDLL:
    """The built library, with every function's signature declared; one per process."""
    lib = ctypes.CDLL(str(build()))
    declare(lib)
    return lib


class Drive(ctypes.Structure):
    _fields_ = [
        ("steer_cdeg", ctypes.c_int16),
        ("speed_mm_s", ctypes.c_int16),
        ("ttl_ms", ctypes.c_uint16),
        ("expires_ms", ctypes.c_uint32),
        ("lateral_mm_s", ctypes.c_int16),
    ]


class Telemetry(ctypes.Structure):
    _fields_ = [
        ("state", ctypes.c_uint8),
        ("reason", ctypes.c_uint8),
        ("last_seq", ctypes.c_uint8),
        ("last_seq_age_ms", ctypes.c_uint16),
        ("crc_errors", ctypes.c_uint16),
        ("seq_gaps", ctypes.c_uint16),
        ("rejected", ctypes.c_uint16),
        ("late_rejected", ctypes.c_uint16),
        ("steer_cdeg", ctypes.c_int16),
        ("speed_mm_s", ctypes.c_int16),
        ("enc_left", ctypes.c_int32),
        ("enc_right", ctypes.c_int32),
        ("uptime_ms", ctypes.c_uint32),
        ("lateral_mm_s", ctypes.c_int16),
    ]


class Event(ctypes.Structure):
    _fields_ = [
        ("code", ctypes.c_uint8),
        ("state", ctypes.c_uint8),
        ("detail", ctypes.c_uint16),
        ("uptime_ms", ctypes.c_uint32),
    ]


class Payload(ctypes.Union):
    _fields_ = [("drive", Drive), ("estop_reason", ctypes.c_uint8), ("telemetry", Telemetry), ("event", Event)]


class Packet(ctypes.Structure):
    _fields_ = [("msg_id", ctypes.c_uint8), ("seq", ctypes.c_uint8), ("u", Payload)]


class DecodeStats(ctypes.Structure):
    _fields_ = [
        (name, ctypes.c_uint32)
        for name in (
            "frames",
            "cobs_errors",
            "short_frames",
            "bad_version",
            "unknown_flags",
            "unknown_ids",
            "bad_lengths",
            "crc_errors",
            "oversize",
            "foreign_version",
        )
    ]


class Decoder(ctypes.Structure):
    _fields_ = [
        ("buf", ctypes.c_uint8 * 37),  # NAV_MAX_ENCODED
        ("len", ctypes.c_uint8),
        ("overflowed", ctypes.c_uint8),
        ("stats", DecodeStats),
    ]


class Setpoint(ctypes.Structure):
    _fields_ = [("steer_cdeg", ctypes.c_int16), ("speed_mm_s", ctypes.c_int16), ("lateral_mm_s", ctypes.c_int16)]


class Measured(ctypes.Structure):
    _fields_ = [
        ("steer_cdeg", ctypes.c_int16),
        ("speed_mm_s", ctypes.c_int16),
        ("lateral_mm_s", ctypes.c_int16),
        ("enc_left", ctypes.c_int32),
        ("enc_right", ctypes.c_int32),
    ]


class Trace(ctypes.Structure):
    _fields_ = [
        ("kind", ctypes.c_uint8),
        ("seq", ctypes.c_uint8),
        ("state", ctypes.c_uint8),
        ("reason", ctypes.c_uint8),
        ("was_driving", ctypes.c_uint8),
        ("drive", Drive),
        ("last_valid_us", ctypes.c_int64),
    ]


class Status(ctypes.Structure):
    _fields_ = [
        ("state", ctypes.c_uint8),
        ("reason", ctypes.c_uint8),
        ("seq_gaps", ctypes.c_uint32),
        ("commands_rejected", ctypes.c_uint32),
        ("late_rejected", ctypes.c_uint32),
        ("last_valid_us", ctypes.c_int64),
    ]


TRANSMIT = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint8), ctypes.c_size_t)
SET_OUTPUTS = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.POINTER(Setpoint))
READ_SENSORS = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.POINTER(Measured))
TRACE = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.POINTER(Trace))


class Hooks(ctypes.Structure):
    _fields_ = [
        ("ctx", ctypes.c_void_p),
        ("transmit", TRANSMIT),
        ("set_outputs", SET_OUTPUTS),
        ("read_sensors", READ_SENSORS),
        ("trace", TRACE),
    ]


class Config(ctypes.Structure):
    _fields_ = [("version", ctypes.c_uint8), ("strafes", ctypes.c_uint8)]


def declare(lib: ctypes.CDLL) -> None:
    """Every exported function's signature, so ctypes converts arguments instead of guessing."""
    u8p, size = ctypes.POINTER(ctypes.c_uint8), ctypes.c_size_t
    c, i64 = ctypes.c_void_p, ctypes.c_int64
    signatures = {
        "nav_cobs_encode": (size, [u8p, size, u8p, size]),
        "nav_cobs_decode": (ctypes.c_int, [u8p, size, u8p, size, ctypes.POINTER(size)]),
        "nav_crc16": (ctypes.c_uint16, [u8p, size, ctypes.c_uint16]),
        "nav_encode_frame": (size, [ctypes.POINTER(Packet), ctypes.c_uint8, u8p, size]),
        "nav_parse_frame": (ctypes.c_int, [u8p, size, ctypes.POINTER(Packet), u8p]),
        "nav_decoder_init": (None, [ctypes.POINTER(Decoder)]),
        "nav_decoder_reset": (None, [ctypes.POINTER(Decoder)]),
        "nav_decoder_push": (ctypes.c_int, [ctypes.POINTER(Decoder), ctypes.c_uint8, ctypes.POINTER(Packet)]),
        "nav_controller_size": (size, []),
        "nav_controller_init": (None, [c, ctypes.POINTER(Config), ctypes.POINTER(Hooks), i64]),
        "nav_controller_receive": (None, [c, u8p, size, i64]),
        "nav_controller_tick": (None, [c, i64]),
        "nav_controller_trip": (None, [c, i64]),
        "nav_controller_telemetry": (None, [c, i64, ctypes.POINTER(Measured), ctypes.POINTER(Telemetry)]),
        "nav_controller_status": (ctypes.POINTER(Status), [c]),
        "nav_controller_decode_stats": (ctypes.POINTER(DecodeStats), [c]),
    }
    for name, (restype, argtypes) in signatures.items():
        function = getattr(lib, name)
        function.restype = restype
        function.argtypes = argtypes
