"""navrun as a systemd service (docs/deploy.md): sd_notify and the watchdog, the unit and udev
rule it writes, and `navrun service`."""
