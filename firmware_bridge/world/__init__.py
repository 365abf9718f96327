"""The closed-loop worlds: courses from a seed, cameras, styles, the referee and the world process.

It may import firmware_bridge and profiles; runtime never imports it (an import-linter contract).
"""
