"""The C library's host programs: the vector check reads docs/protocol.md's table itself, the fuzz
targets replay what fuzzing kept under the sanitizers, and a short libFuzzer run finds nothing."""

import random
import shutil
import subprocess
from pathlib import Path

import pytest

from firmware_bridge.c_fuzz import C_TARGETS, build_fuzzer, build_replay
from firmware_bridge.c_library import SOURCES, build_program

from .test_protocol_vectors import VECTORS

ROOT = Path(__file__).resolve().parents[2]
SPEC = ROOT / "docs" / "protocol.md"
KEPT = Path(__file__).parent / "fuzz_regressions"
COMPILERS = [cc for cc in ("gcc", "clang") if shutil.which(cc)]
needs_compiler = pytest.mark.skipif(not COMPILERS, reason="no C compiler here (gcc or clang)")


@pytest.fixture(scope="module", params=COMPILERS)
def vector_check(request, tmp_path_factory) -> Path:
    return build_program(
        "vector_check", ("host/vector_check.c", *SOURCES), ("-O2",), request.param, tmp_path_factory.mktemp("vc")
    )


@needs_compiler
def test_every_vector_of_the_spec_decodes_and_encodes_in_c(vector_check):
    done = subprocess.run([str(vector_check), str(SPEC)], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stdout
    assert done.stdout.splitlines()[-1] == f"{len(VECTORS)} vectors, 0 failed"  # the rows the Python tests read


@needs_compiler
@pytest.mark.parametrize(
    ("old", "new", "says"),
    [
        ("| ESTOP | 3 | `reason=1` |", "| ESTOP | 3 | `reason=2` |", "ESTOP.reason decoded 1, the spec says 2"),
        ("ttl_ms=150 expires_ms=123456 lateral_mm_s=0` | `09 30 01 07 a2 fe dc 05 96 04 40 e2 01 01 01 03 ea f7 00`",
         "ttl_ms=150 expires_ms=123456 lateral_mm_s=0` | `09 30 01 07 a2 fe dc 05 96 04 40 e2 01 01 01 03 ea f8 00`",
         "DRIVE seq 7 did not decode to itself"),
        ("speed_mm_s=0 ttl_ms=100 expires_ms=0 lateral_mm_s=0`", "speed_mm_s=0 ttl_ms=100 expires_ms=0`",
         "4 fields for DRIVE, which has 5"),
    ],
)  # fmt: skip
def test_the_vector_check_fails_on_a_wrong_row(vector_check, tmp_path, old, new, says):
    text = SPEC.read_text(encoding="utf-8")
    assert old in text
    tampered = tmp_path / "protocol.md"
    tampered.write_text(text.replace(old, new), encoding="utf-8")
    done = subprocess.run([str(vector_check), str(tampered)], capture_output=True, text=True, check=False)
    assert done.returncode == 1
    assert says in done.stdout
    assert done.stdout.splitlines()[-1] == f"{len(VECTORS)} vectors, 1 failed"


@needs_compiler
@pytest.mark.parametrize("target", sorted(C_TARGETS))
def test_kept_and_random_inputs_pass_the_c_fuzz_targets_under_the_sanitizers(target, tmp_path):
    kept = sorted((KEPT / target).iterdir())
    assert kept, f"nothing kept for {target}"
    rng = random.Random(target)
    randoms = []
    for i in range(300):
        path = tmp_path / f"random-{i}"
        path.write_bytes(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 400))))
        randoms.append(path)
    replay = build_replay(target, COMPILERS[0], tmp_path / "build")
    done = subprocess.run([str(replay), *map(str, kept + randoms)], capture_output=True, text=True, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == f"fuzz_replay: {len(kept) + len(randoms)} inputs passed"


@pytest.mark.skipif(not shutil.which("clang"), reason="libFuzzer comes with clang, not installed here")
@pytest.mark.parametrize("target", sorted(C_TARGETS))
def test_a_short_bounded_libfuzzer_run_finds_no_crash(target, tmp_path):
    """CI's short fuzz; the long runs and what they found are in docs/reliability.md."""
    fuzzer = build_fuzzer(target, tmp_path / "build")
    corpus = tmp_path / "corpus"
    shutil.copytree(KEPT / target, corpus)
    done = subprocess.run(
        [str(fuzzer), "-runs=20000", "-seed=1", f"-artifact_prefix={tmp_path}/", str(corpus)],
        capture_output=True,
        text=True,
        check=False,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "Done 20000 runs" in done.stderr
    assert not list(tmp_path.glob("crash-*"))
