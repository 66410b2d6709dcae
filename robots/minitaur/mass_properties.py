"""Estimated mass properties of the Minitaur's parts, as Pinocchio spatial inertias.

The URDF's inertias are placeholders (1.0 kg m^2), so every inertia here is an ESTIMATE from
uniform boxes, cylinders and bars with the masses and sizes of ``parameters.toml``.

Leg lumping (the serial-chain approximation of the 5-bar). A leg is modelled by two bodies:

* the *thigh*, carried by the leg-angle joint: the two upper links, placed rigidly at the
  reference opening m_ref;
* the *shin*, carried by the extension joint (origin at the toe): the two lower links, placed
  rigidly at m_ref.

Exact: by the 5-bar's mirror symmetry both link pairs have their centre of mass on the leg axis,
so mass and centre-of-mass positions are right at m_ref. Approximated: (1) as the leg extends the
links rotate relative to the leg axis (the upper pair at rate dm/dt); that kinetic energy, and the
drift of the pair centres with m (upper pair at -l1 cos(m)/2 from the hip, lower pair
sqrt(l2^2 - l1^2 sin^2 m)/2 from the toe, i.e. 0.087-0.1 m), are frozen at m_ref; (2) all links lie
in the leg plane (the real upper links sit ~0.03 m to either side); (3) motor rotor inertia is
neglected (direct drive, ratio 1; the motors' full mass is on the trunk).
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from robots.minitaur.geometry import extension_from_opening
from robots.minitaur.parameters import MinitaurParameters


def bar_inertia(mass_kg: float, length_m: float, width_m: float, start, end) -> pin.Inertia:
    """Uniform square bar of side ``width_m`` from ``start`` to ``end`` (3-vectors in the body frame).

    Its length is given separately because the placed endpoints only set the direction; the
    bar's centre is the midpoint of the endpoints.
    """
    start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    axis = (end - start) / np.linalg.norm(end - start)
    transverse = mass_kg * (length_m**2 + width_m**2) / 12.0
    axial = mass_kg * width_m**2 / 6.0
    rotational = transverse * (np.eye(3) - np.outer(axis, axis)) + axial * np.outer(axis, axis)
    return pin.Inertia(mass_kg, 0.5 * (start + end), rotational)


def box_inertia(mass_kg: float, size_m, centre_m) -> pin.Inertia:
    """Uniform box of edge lengths ``size_m`` (x, y, z) centred at ``centre_m``, axes aligned."""
    box = pin.Inertia.FromBox(mass_kg, *size_m)
    return pin.SE3(np.eye(3), np.asarray(centre_m, dtype=float)).act(box)


def y_cylinder_inertia(mass_kg: float, radius_m: float, length_m: float, centre_m) -> pin.Inertia:
    """Uniform cylinder whose axis is the body's y axis (a hip motor), centred at ``centre_m``."""
    cylinder_along_z = pin.Inertia.FromCylinder(mass_kg, radius_m, length_m)
    z_to_y = pin.utils.rotate("x", np.pi / 2)
    return pin.SE3(z_to_y, np.asarray(centre_m, dtype=float)).act(cylinder_along_z)


def _link_points(opening_rad: float, params: MinitaurParameters):
    """Knees and toe in the leg frame at leg angle 0 (x forward, z up, origin at the hip).

    Knee i at l1 (-sin(+-m), cos(+-m)) (see geometry.knee_positions_in_leg_plane with theta = 0);
    toe straight down at r(m).
    """
    l1 = params.upper_link_length_m
    knees = [np.array([-l1 * np.sin(s * opening_rad), 0.0, l1 * np.cos(s * opening_rad)]) for s in (1.0, -1.0)]
    toe = np.array([0.0, 0.0, -float(extension_from_opening(opening_rad, params))])
    return knees, toe


def thigh_inertia(opening_rad: float, params: MinitaurParameters) -> pin.Inertia:
    """Both upper links at opening m, in the leg-angle joint frame (origin at the hip)."""
    knees, _ = _link_points(opening_rad, params)
    total = pin.Inertia.Zero()
    for knee in knees:
        total += bar_inertia(params.upper_link_mass_kg, params.upper_link_length_m, params.link_width_m, np.zeros(3), knee)
    return total


def shin_inertia(opening_rad: float, params: MinitaurParameters) -> pin.Inertia:
    """Both lower links at opening m, in the extension joint frame (origin at the toe)."""
    knees, toe = _link_points(opening_rad, params)
    total = pin.Inertia.Zero()
    for knee in knees:
        total += bar_inertia(params.lower_link_mass_kg, params.lower_link_length_m, params.link_width_m, toe - toe, knee - toe)
    return total


def trunk_inertia(params: MinitaurParameters) -> pin.Inertia:
    """Trunk box (its mass centre at ``trunk_mass_offset_x_m`` fore-aft), side plates and all
    eight hip motors, in the trunk frame."""
    p = params
    total = box_inertia(p.trunk_box_mass_kg, p.trunk_box_size_m, [p.trunk_mass_offset_x_m, 0.0, 0.0])
    for side in (1.0, -1.0):
        total += box_inertia(p.side_plate_mass_kg, p.side_plate_size_m, [0.0, side * p.side_plate_y_m, 0.0])
    motor_offsets = np.linspace(-p.motor_lateral_offset_m, p.motor_lateral_offset_m, p.motors_per_leg)
    for fore in (1.0, -1.0):
        for side in (1.0, -1.0):
            for offset in motor_offsets:
                centre = [fore * p.hip_x_m, side * p.hip_y_m + offset, p.hip_z_m]
                total += y_cylinder_inertia(p.motor_mass_kg, p.motor_radius_m, p.motor_length_m, centre)
    return total
