"""What a process navrun spawns (the simulated controller, the world) does first.

systemd sends `systemctl kill -s SIGUSR1` to every process of the unit, and a terminal's hangup
reaches its whole process group. SIGUSR1 asks navrun for its report and SIGHUP asks it to stop
safely; either would kill a child at its default action, and the child is the camera and the
controller the safe stop still needs. navrun stops its children itself, with SIGTERM.
"""

import signal

UNIT_WIDE = (signal.SIGUSR1, signal.SIGHUP)


def outlive_unit_wide_signals() -> None:
    for signum in UNIT_WIDE:
        signal.signal(signum, signal.SIG_IGN)
