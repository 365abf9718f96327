"""Every process one package of navrun starts from another by module name (`python -m NAME`).

An import-linter contract cannot see these: a name that moved would only fail when the process
is started. They are listed here, and a test checks that each one still exists.
"""

NAVRUN = "runtime.cli"  # the navrun command itself: `navrun eval` drives each course as one run
WORLD = "sim"  # the simulated world, which navrun --sim starts (runtime/sources/sim_world.py)
TORCH_BASELINE = "export.torch_baseline"  # the PyTorch timing that `navrun bench --compare` runs beside

CROSS_PACKAGE = (NAVRUN, WORLD, TORCH_BASELINE)
