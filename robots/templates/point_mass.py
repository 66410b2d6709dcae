"""Flight of a point mass carrying a massless leg: the state both the SLIP and the monopod use.

State (x, y, vx, vy, x_foot): position (m) and velocity (m/s) of the mass, and the foot's
horizontal position (m), which is set by the touchdown reset and does not move in flight.
"""
from __future__ import annotations

import casadi as ca

from stability.system import FALLING, RISING, Guard, Mode


def ballistic_field(x, gravity):
    """x' in flight: free fall, the foot at rest (eq. ``flight`` in the plane)."""
    return ca.vertcat(x[2], x[3], 0.0, -gravity, 0.0)


def ballistic_flow(x0, t, gravity):
    """The closed-form flight from x0 after t seconds (the engine's ``Mode.flow``)."""
    return ca.vertcat(x0[0] + x0[2] * t, x0[1] + x0[3] * t - 0.5 * gravity * t**2, x0[2], x0[3] - gravity * t,
                      x0[4])


def leg_vector(x):
    """(x - x_foot, y): from the foot to the mass (m)."""
    return x[0] - x[4], x[1]


def leg_length(x):
    """Distance from the foot to the mass (m)."""
    dx, dy = leg_vector(x)
    return ca.sqrt(dx**2 + dy**2)


def flight_mode(gravity: int, touchdown_height, place_foot, touchdown_condition: str):
    """Ballistic flight with touchdown (-> stance, the foot placed), apex and a ground failure.

    ``gravity`` is the index of gravity in the parameter vector; ``touchdown_condition`` says, in
    the failure message, what an apex too low for a touchdown means for the model.
    """
    return Mode(
        "flight",
        lambda x, p: ballistic_field(x, p[gravity]),
        (
            Guard("touchdown", lambda x, p: x[1] - touchdown_height(p), FALLING, next_mode="stance",
                  reset=place_foot),
            Guard("apex", lambda x, p: x[3], FALLING, next_mode="flight"),
            Guard("ground", lambda x, p: x[1], FALLING,
                  failure=f"the mass reached the ground in flight without a touchdown ({touchdown_condition})"),
        ),
        flow=lambda x0, t, p: ballistic_flow(x0, t, p[gravity]),
    )


def stance_mode(stance_field, rest_length: int, liftoff_conditions=()):
    """Stance on the foot until the leg is back at its rest length (index ``rest_length`` in p)."""
    return Mode(
        "stance",
        stance_field,
        (
            Guard("liftoff", lambda x, p: leg_length(x) - p[rest_length], RISING, next_mode="flight",
                  conditions=tuple(liftoff_conditions)),
            Guard("ground", lambda x, p: x[1], FALLING,
                  failure="the mass reached the ground (y = 0) in stance: the leg collapsed"),
        ),
    )
