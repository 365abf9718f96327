"""navrun as an autopilot's companion computer: steering an ArduPilot Rover over MAVLink
(docs/mavlink.md). Needs the `mavlink` extra (pymavlink); nothing here imports it until a link opens."""
