"""Flight of a point mass carrying a massless leg: the state both the SLIP and the monopod use.

State (x, y, vx, vy, x_foot): position (m) and velocity (m/s) of the mass, and the foot's
horizontal position (m), which is set by the touchdown reset and does not move in flight.
"""
from __future__ import annotations

import casadi as ca


def ballistic_field(x, gravity):
    """x' in flight: free fall, the foot at rest (eq. ``flight`` in the plane)."""
    return ca.vertcat(x[2], x[3], 0.0, -gravity, 0.0)


def ballistic_flow(x0, t, gravity):
    """The closed-form flight from x0 after t seconds (the engine's ``Mode.flow``)."""
    return ca.vertcat(x0[0] + x0[2] * t, x0[1] + x0[3] * t - 0.5 * gravity * t**2, x0[2], x0[3] - gravity * t,
                      x0[4])
