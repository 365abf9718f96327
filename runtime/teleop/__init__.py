"""Driving by hand: `navrun teleop`, its inputs (a gamepad, the web page) and the dead man's switch."""
