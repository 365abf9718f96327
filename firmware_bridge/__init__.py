"""Everything on the serial wire between navrun and the motor controller, and the controller side of it."""
