"""`navrun faults`: the fault matrix, scenario by scenario, against the real loop and HIL setup."""
