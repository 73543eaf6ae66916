"""The TakoBot's wires: their order, eyelet angles and motors (seed 000, Fig. 17)."""

import numpy as np

# Wires, in this order everywhere: a, a^, c, c^ (distal section, through every disc)
# and b, b^, d, d^ (proximal section, ending at the boundary disc). Eyelet angles [rad]
# are an assumption (the seed's Fig. 17 gives no numbers): a at +y so that motor a bends
# the distal section in the y-z plane (the seed's planar tasks), c at +x, and the proximal
# pairs at 45 / 135 degrees, so that motors b and d together bend the proximal section in
# the y-z plane (sec. 4.2: "we actuated motor a, motor b and motor d").
WIRE_NAMES = ("a", "a^", "c", "c^", "b", "b^", "d", "d^")
WIRE_ANGLES = np.deg2rad([90.0, 270.0, 0.0, 180.0, 45.0, 225.0, 135.0, 315.0])
# Motors in the order (a, b, c, d); wire w is driven by motor WIRE_MOTOR[w] with sign
# WIRE_SIGN[w] (+1: pulled when the motor angle grows).
WIRE_MOTOR = np.array([0, 0, 2, 2, 1, 1, 3, 3])
WIRE_SIGN = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
