"""The closed-loop world: courses generated from a seed, renderers, and (to come) the world process.

It may import firmware_bridge and profiles; runtime never imports it (an import-linter contract).
"""
