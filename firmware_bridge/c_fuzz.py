"""The C library's fuzz targets (firmware/host/fuzz_*.c): built for libFuzzer with clang and its
sanitizers, for `navrun fuzz --target c-decoder|c-controller`; or, with any compiler, as a replay
program that runs kept inputs through the same target, for the regression tests."""

import shutil
from pathlib import Path

from firmware_bridge.c_library import SOURCES, build_program, find_compiler
from firmware_bridge.errors import FirmwareBuildError

C_TARGETS = {"c-decoder": "host/fuzz_decoder.c", "c-controller": "host/fuzz_controller.c"}
SANITIZERS = ("-fsanitize=address,undefined", "-fno-sanitize-recover=undefined")
LIBFUZZER_FLAGS = ("-g", "-O1", "-fsanitize=fuzzer", *SANITIZERS)


def build_fuzzer(target: str, out_dir: Path | None = None) -> Path:
    """The libFuzzer binary of a target; it needs clang, whose runtime has libFuzzer."""
    if not shutil.which("clang"):
        raise FirmwareBuildError(f"fuzzing {target} needs clang with libFuzzer: apt-get install clang")
    return build_program(f"fuzz-{target}", (C_TARGETS[target], *SOURCES), LIBFUZZER_FLAGS, "clang", out_dir)


def build_replay(target: str, compiler: str | None = None, out_dir: Path | None = None) -> Path:
    """A program that runs each file it is given through the target, under the sanitizers."""
    sources = ("host/fuzz_replay.c", C_TARGETS[target], *SOURCES)
    return build_program(f"replay-{target}", sources, ("-g", "-O1", *SANITIZERS), compiler or find_compiler(), out_dir)
