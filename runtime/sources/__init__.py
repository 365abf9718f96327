"""Where a run's frames come from and its commands go: a camera and a port, the simulated
controller behind `sim://`, or the simulated world as a child process."""
