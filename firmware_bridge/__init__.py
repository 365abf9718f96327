"""Everything on the serial wire: the protocol, MotorLink, the simulated controller (the serial
simulator of hardware-in-the-loop), the HIL harness and the controller's C firmware; and the rate
keeper, standard library only, low enough in the house for every package's fixed-rate loop."""
