"""`navrun fuzz --target decoder|profile|c-decoder|c-controller [--runs N] [--duration S]`: coverage-guided fuzzing
with libFuzzer, through atheris for the Python targets and natively for the C firmware's.

decoder: the fuzzer's bytes choose a stream of valid frames, then how it is damaged on the wire
  (flipped bits, replaced, dropped and inserted bytes, spliced-in runs of other frames) and how it
  is cut into reads. The StreamDecoder must never raise, never buffer more than one frame, and
  never yield a packet that was not sent: that would be a forged message, and is reported as a
  crash. (A spliced run may deliver a sent packet twice: a replay, which the controller's sequence
  check refuses.)
profile: the fuzzer's bytes are a profile layer (TOML) and --set assignments over a bundled profile.
  The loader must return a valid profile or raise ProfileError (one line); anything else is a crash.

c-decoder, c-controller: the C library's targets in firmware_bridge/firmware/host/, built with
  clang's libFuzzer and the address and undefined-behaviour sanitizers (their comments say what
  each checks).

Crashes are written as crash-* files into --artifacts; tests/firmware_bridge/fuzz_regressions/ keeps
the ones found, and a test replays them. The Python targets need the `fuzz` extra (pip install
'navrun[fuzz]'); the C targets need clang.
"""

import argparse
import importlib
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from types import FunctionType, ModuleType
from typing import Any

from firmware_bridge.c_fuzz import C_TARGETS, build_fuzzer
from firmware_bridge.protocol import (
    MAX_ENCODED_FRAME,
    Arm,
    Disarm,
    Drive,
    Estop,
    Event,
    Message,
    Packet,
    StreamDecoder,
    Telemetry,
    encode_frame,
)
from profiles import ProfileError, load_profile
from profiles.loader import PROFILE_DIR

HELP = "fuzz the protocol decoder or the profile loader (atheris, the fuzz extra), or the C firmware (clang)"
TARGETS = ("decoder", "profile", *C_TARGETS)


class Input:
    """The fuzzer's bytes, read as choices; past their end every choice is 0."""

    def __init__(self, data: bytes) -> None:
        self.data = data
        self.at = 0

    def byte(self) -> int:
        value = self.data[self.at] if self.at < len(self.data) else 0
        self.at += 1
        return value

    def number(self, size: int) -> int:
        return int.from_bytes(bytes(self.byte() for _ in range(size)), "little")

    def signed(self, size: int) -> int:
        bits = 8 * size
        value = self.number(size)
        return value - (1 << bits) if value >= 1 << (bits - 1) else value

    def rest(self) -> bytes:
        return self.data[self.at :]


def _message(choice: Input) -> Message:
    kind = choice.byte() % 6
    if kind == 0:
        return Drive(choice.signed(2), choice.signed(2), choice.number(2), choice.number(4))
    if kind == 1:
        return Arm()
    if kind == 2:
        return Disarm()
    if kind == 3:
        return Estop(choice.byte())
    if kind == 4:
        fields = [choice.byte(), choice.byte(), choice.byte(), *(choice.number(2) for _ in range(5))]
        fields += [choice.signed(2), choice.signed(2), choice.signed(4), choice.signed(4), choice.number(4)]
        return Telemetry(*fields)
    return Event(choice.byte(), choice.byte(), choice.number(2), choice.number(4))


def damaged_stream(data: bytes) -> tuple[list[Packet], bytes, list[int]]:
    """(packets sent, the bytes that arrived, the read sizes) chosen by data."""
    choice = Input(data)
    sent = [Packet(choice.byte(), _message(choice)) for _ in range(1 + choice.byte() % 12)]
    wire = bytearray(b"".join(encode_frame(p.message, p.seq) for p in sent))
    for _ in range(choice.byte() % 8):
        position = choice.number(2) % (len(wire) + 1)
        kind = choice.byte() % 5
        if kind == 0 and position < len(wire):
            wire[position] ^= 1 << (choice.byte() % 8)
        elif kind == 1 and position < len(wire):
            wire[position] = choice.byte()
        elif kind == 2 and position < len(wire):
            del wire[position]
        elif kind == 3:
            wire.insert(position, choice.byte())
        else:  # a run of the stream itself, elsewhere: what a replaying or duplicating line does
            start = choice.number(2) % (len(wire) + 1)
            wire[position:position] = wire[start : start + choice.byte() % 48]
    cuts = [1 + b % 64 for b in choice.rest()[:32]]
    return sent, bytes(wire), cuts


def check_decoder(data: bytes) -> None:
    sent, wire, cuts = damaged_stream(data)
    decoder = StreamDecoder()
    got: list[Packet] = []
    start = 0
    for cut in [*cuts, len(wire)]:
        got += decoder.feed(wire[start : start + cut])
        start += cut
        if decoder.buffered > MAX_ENCODED_FRAME:
            raise AssertionError(f"the decoder buffers {decoder.buffered} bytes, over one frame")
    for packet in got:  # a spliced run may repeat packets that were sent: replays, not forgeries
        if packet not in sent:
            raise AssertionError(f"forged: {packet} was never sent; sent {sent}")


def check_profile(data: bytes) -> None:
    text = data.decode("utf-8", errors="replace")
    layer, _, assignments = text.partition("\n--\n")
    with tempfile.TemporaryDirectory() as tmp:
        config = Path(tmp) / "layer.toml"
        config.write_text(layer, encoding="utf-8")
        sets = [line for line in assignments.splitlines() if line][:8]
        try:
            load_profile("spherical", [config], sets, system_dir=None)
        except ProfileError as exc:
            if "\n" in str(exc):
                raise AssertionError(f"a profile error of more than one line: {exc!r}") from exc


CHECKS: dict[str, Callable[[bytes], None]] = {"decoder": check_decoder, "profile": check_profile}
COVERED = {
    "decoder": ("firmware_bridge.protocol", "firmware_bridge.cobs", "firmware_bridge.crc"),
    "profile": ("profiles.loader", "profiles.validate", "profiles.schema", "profiles.toml"),
}


def _seed_profiles(corpus: Path) -> None:
    for path in sorted(PROFILE_DIR.glob("*.toml")):
        (corpus / path.stem).write_text(path.read_text(encoding="utf-8") + "\n--\nrate_hz=50\nfilter.window=5\n")


def _instrument(atheris: Any, module: ModuleType) -> None:
    """Every function and method the module defines (instrumenting all of Python takes a minute)."""
    for value in vars(module).values():
        if getattr(value, "__module__", None) != module.__name__:
            continue
        members = vars(value).values() if isinstance(value, type) else [value]
        for member in members:
            function = getattr(member, "__func__", member)
            if isinstance(function, FunctionType):
                atheris.instrument_func(function)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--target", choices=TARGETS, required=True)
    parser.add_argument("--runs", type=int, default=1_000_000, help="inputs to run (default 1000000)")
    parser.add_argument("--duration", type=int, metavar="S", help="stop after S seconds, if the runs are not done")
    parser.add_argument("--seed", type=int, default=1, help="libFuzzer's seed (default 1)")
    parser.add_argument("--artifacts", type=Path, default=Path("."), help="where crash-* files go (default .)")
    parser.add_argument("--corpus", type=Path, help="corpus to start from and add to (default ARTIFACTS/corpus-TARGET)")


def run(args: argparse.Namespace) -> int:
    if args.runs < 1:
        raise ValueError(f"--runs must be positive, got {args.runs}")
    if args.duration is not None and args.duration < 1:
        raise ValueError(f"--duration must be at least 1 s, got {args.duration}")
    try:
        args.artifacts.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # a file in its place, or no permission
        raise ValueError(f"--artifacts {args.artifacts}: cannot make the folder: {exc.strerror or exc}") from None
    options = [f"-runs={args.runs}", f"-seed={args.seed}", "-print_final_stats=1"]
    if args.duration is not None:
        options.append(f"-max_total_time={args.duration}")
    corpus = args.corpus or args.artifacts / f"corpus-{args.target}"  # kept: the next run goes on from it
    corpus.mkdir(exist_ok=True)
    options += [f"-artifact_prefix={args.artifacts.resolve()}/", str(corpus)]
    if args.target in C_TARGETS:
        binary = build_fuzzer(args.target)
        print(f"navrun fuzz: {args.target}, {args.runs} inputs; libFuzzer reports below", file=sys.stderr, flush=True)
        return subprocess.run([str(binary), *options], check=False).returncode  # non-zero on a crash
    try:
        import atheris
    except ImportError:
        raise ValueError("navrun fuzz needs atheris: pip install 'navrun[fuzz]'") from None
    if args.target == "profile" and not any(corpus.iterdir()):
        _seed_profiles(corpus)  # random bytes are seldom TOML: start from real profiles
    argv = [f"navrun-fuzz-{args.target}", *options]
    check = CHECKS[args.target]
    for module in COVERED[args.target]:  # Python coverage for libFuzzer to steer by, where it matters
        _instrument(atheris, importlib.import_module(module))
    atheris.Setup(argv, check)
    print(f"navrun fuzz: {args.target}, {args.runs} inputs; libFuzzer reports below", file=sys.stderr, flush=True)
    atheris.Fuzz()  # libFuzzer ends the process: 0 when every input passed, non-zero on a crash
    return 0
