"""What navrun shows outside the loop, fed off the control thread: the page it serves (`--web`) and
Foxglove live (`--live`)."""
