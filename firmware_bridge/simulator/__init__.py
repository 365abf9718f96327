"""An emulated motor controller: the firmware from docs/protocol.md, plant models, faults, and a pty host."""
