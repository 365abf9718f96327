"""The processes one package starts from another by module name exist under those names."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

from runtime.processes import CROSS_PACKAGE


@pytest.mark.parametrize("module", CROSS_PACKAGE)
def test_each_module_started_by_name_runs_as_python_dash_m(module):
    spec = importlib.util.find_spec(module)
    assert spec is not None, f"no module {module}"
    runnable = spec.submodule_search_locations is None or importlib.util.find_spec(f"{module}.__main__")
    assert runnable, f"{module} is a package without __main__: python -m {module} does not run"
    result = subprocess.run([sys.executable, "-m", module, "--help"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0 and "usage" in result.stdout.lower(), result.stderr


def test_no_other_module_is_started_by_a_name_written_out():
    """A `-m` target of another package is taken from runtime.processes, not spelt again."""
    root = Path(__file__).resolve().parents[1]
    for package in ("runtime", "sim", "firmware_bridge", "export"):
        for path in (root / package).rglob("*.py"):
            text = path.read_text(encoding="utf-8")
            for module in CROSS_PACKAGE:
                if module.split(".")[0] != package:
                    assert f'"-m", "{module}"' not in text, f"{path}: python -m {module} spelt out"
