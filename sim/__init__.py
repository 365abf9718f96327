"""The simulated worlds: courses from a seed, cameras, styles, experts, the referee, the world
process (`python -m sim`) and `navrun eval`.

It may import runtime, firmware_bridge and profiles; none of them imports it, and it never imports
export (import-linter contracts in pyproject.toml).
"""
