"""One period of the robot's pronking orbit, sampled: what the anchoring test and the cost of
transport are computed from.

:func:`sample_orbit` simulates one return from a fixed point of the apex map with each segment
sampled on ``points`` instants (the engine's event-driven simulation, the same flow the map
differentiates) and tabulates per sample: the legs in stance, every leg's extension chi_j [m]
and rate [m/s], the centre of mass height [m] and vertical velocity [m/s], trunk roll and pitch
[rad], the fore-aft position of the trunk [m, in the heading frame of the apex], each motor's
current [A], and the Joule, battery (electrical) and joint mechanical powers [W] of the
actuator model (:mod:`robots.minitaur.controller`); and the kinetic energy lost at each
touchdown (plastic impacts), which on a periodic orbit must equal the net work of the joints
(pinned toes do no work): the check :mod:`studies.analysis.cost_of_transport` reports.  :func:`time_average` integrates a sampled
signal over the period by Simpson's rule segment by segment (so the jumps at impacts are not
smeared across an event; with 200 samples per segment the orbit's energy balance closes to
1.3e-4 relative at k_st = 5.83, where the trapezoidal rule left 3.6e-3).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np
import pinocchio as pin
from scipy.integrate import simpson, trapezoid

from robots.minitaur.diagnostics import kinetic_energy, normalised_q, rpy
from robots.minitaur.hybrid import hybrid_of
from robots.minitaur.modes import mode_legs
from robots.minitaur.pinocchio_model import leg_indices
from robots.model import Model
from stability import first_return

#: Samples per segment (the orbit of the vertical gait has 6-10 segments over ~0.25 s).
CYCLE_POINTS = 200


@dataclass
class OrbitSamples:
    """Arrays over one period; ``segment[i]`` numbers the segment sample i belongs to."""

    t: np.ndarray                      # s, from the apex
    segment: np.ndarray                # int
    legs: tuple[str, ...]
    in_stance: dict[str, np.ndarray]   # bool per leg
    extension: dict[str, np.ndarray]   # m, chi_j
    extension_rate: dict[str, np.ndarray]  # m/s
    com_height: np.ndarray             # m
    com_vertical_velocity: np.ndarray  # m/s
    roll: np.ndarray                   # rad
    pitch: np.ndarray                  # rad
    forward: np.ndarray                # m, trunk position along the apex heading
    currents: dict[str, np.ndarray]    # A, shape (n, 2) per leg (motor 0, motor 1)
    joule_heat: np.ndarray             # W, sum over motors of R I^2
    electrical_power: np.ndarray       # W, battery power (negative: regenerating)
    mechanical_power: np.ndarray       # W, tau . v over the leg joints
    period: float                      # s
    forward_per_hop: float             # m
    impact_losses_J: tuple = ()        # kinetic energy lost at each touchdown of the period (J)

    @property
    def any_stance(self) -> np.ndarray:
        return np.any(np.vstack([self.in_stance[l] for l in self.legs]), axis=0)


def orbit_period(model: Model, params: Mapping[str, float], z, points: int = CYCLE_POINTS, returns: int = 1):
    """The simulated return from the apex point ``z`` (``stability.first_return``; ``returns`` = k:
    the k returns of a period-k orbit), each segment sampled on ``points`` instants: what
    :func:`sample_orbit` tabulates."""
    if points < 2:
        raise ValueError(f"points = {points!r} must be >= 2")
    return first_return(model.system, model.section, np.asarray(z, float), model.vector(params),
                        t_max=model.max_period, dense_points=points, rtol=1e-10, returns=returns)


def _forward(traj, seg_ids: np.ndarray, X: np.ndarray, section) -> np.ndarray:
    """The trunk's forward travel at each sample [m]: within each return to the section, along the
    heading (yaw) at that return's start, the returns' travels added up. Over one return it is the
    displacement along the start heading; over the k returns of a period-k orbit, the sum of each
    hop's forward travel in its own heading frame (the orbit is periodic in that frame, not in the
    world's: a turning gait's later hops point elsewhere)."""
    ends = [k for k, e in enumerate(traj.events) if (e.mode, e.guard) == (section.mode, section.guard)]
    return_of_segment = np.searchsorted(np.array(ends), np.arange(len(traj.segments)))   # return j ends at segment ends[j]
    ret = return_of_segment[seg_ids]
    forward = np.zeros(len(X))
    travelled = 0.0
    for j in np.unique(ret):
        rows = np.flatnonzero(ret == j)
        yaw = rpy(X[rows[0], 3:7])[2]
        step = (X[rows, :2] - X[rows[0], :2]) @ np.array([math.cos(yaw), math.sin(yaw)])
        forward[rows] = travelled + step
        travelled += float(step[-1])
    return forward


def sample_orbit(model: Model, params: Mapping[str, float], z, points: int = CYCLE_POINTS,
                 trajectory=None) -> OrbitSamples:
    """Sample one period of the orbit through the apex point ``z`` of the robot ``model``
    (``trajectory``: :func:`orbit_period`'s, if already simulated)."""
    h = hybrid_of(model)
    p = model.vector(params)
    traj = trajectory if trajectory is not None else orbit_period(model, params, z, points)
    legs = tuple(h.legs)
    idx = {leg: leg_indices(h.pin_model, leg) for leg in legs}
    data = h.pin_model.createData()
    rows, seg_ids, stance_rows, out_rows = [], [], [], []
    for k, seg in enumerate(traj.segments):
        stance = mode_legs(seg.mode)
        fn = h.mode_outputs(seg.mode)
        for t, x in zip(seg.t, seg.x):
            rows.append((t, x))
            seg_ids.append(k)
            stance_rows.append(tuple(leg in stance for leg in legs))
            out_rows.append(h.unpack_outputs(seg.mode, fn(x, p)))
    t = np.array([r[0] for r in rows])
    X = np.array([r[1] for r in rows])
    nq = h.nq
    com_z, com_vz, roll, pitch = [], [], [], []
    for x in X:
        q = normalised_q(h, x)
        v = np.array(x[nq:])
        pin.centerOfMass(h.pin_model, data, q, v)
        com_z.append(float(data.com[0][2])); com_vz.append(float(data.vcom[0][2]))
        r_, p_, _ = rpy(q[3:7])
        roll.append(r_); pitch.append(p_)
    forward = _forward(traj, np.array(seg_ids), X, model.section)
    return OrbitSamples(
        t=t - t[0], segment=np.array(seg_ids), legs=legs,
        in_stance={leg: np.array([s[j] for s in stance_rows]) for j, leg in enumerate(legs)},
        extension={leg: X[:, idx[leg].q_extension].copy() for leg in legs},
        extension_rate={leg: X[:, nq + idx[leg].v_extension].copy() for leg in legs},
        com_height=np.array(com_z), com_vertical_velocity=np.array(com_vz),
        roll=np.array(roll), pitch=np.array(pitch), forward=forward,
        currents={leg: np.array([np.asarray(o["currents"][leg], float) for o in out_rows]) for leg in legs},
        joule_heat=np.array([float(o["joule_heat"]) for o in out_rows]),
        electrical_power=np.array([float(o["electrical_power"]) for o in out_rows]),
        mechanical_power=np.array([float(o["mechanical_power"]) for o in out_rows]),
        period=float(traj.t[-1] - traj.t[0]), forward_per_hop=float(forward[-1]),
        impact_losses_J=tuple(kinetic_energy(h, e.state_before) - kinetic_energy(h, e.state_after)
                              for e in traj.events if e.guard.startswith("touchdown_")),
    )



def time_average(samples: OrbitSamples, values: np.ndarray, mask: np.ndarray | None = None) -> float:
    """(1/T) * integral of ``values`` over the period (Simpson's rule within each segment).

    ``mask`` (bool per sample) restricts the integral to the segments where it holds (e.g. a
    leg's stance) and divides by their total duration instead of the period.
    """
    values = np.asarray(values, float)
    total, duration = 0.0, 0.0
    for k in np.unique(samples.segment):
        sel = samples.segment == k
        if mask is not None and not np.all(mask[sel]):
            continue
        ts = samples.t[sel]
        total += float(simpson(values[sel], x=ts) if ts.size >= 3 else trapezoid(values[sel], x=ts))
        duration += float(ts[-1] - ts[0])
    if duration <= 0.0:
        raise ValueError("time_average: the mask selects no segment of positive duration")
    return total / duration


#: Samples of the normalised stance phase on which stance arcs are compared.
PHASE_SAMPLES = 101


def resample_arc(t, x1, x2) -> np.ndarray:
    """(x1, x2) on PHASE_SAMPLES points of the normalised phase (t - t0) / (t1 - t0)."""
    s = (t - t[0]) / (t[-1] - t[0])
    grid = np.linspace(0.0, 1.0, PHASE_SAMPLES)
    return np.column_stack([np.interp(grid, s, x1), np.interp(grid, s, x2)])


def robot_arc(samples, params: Mapping[str, float], omega_ss: float) -> np.ndarray:
    """The robot's stance arc: averaged deflection and rate of the active legs, first touchdown
    to last liftoff of the period (:class:`studies.analysis.robot_cycle.OrbitSamples`)."""
    legs = samples.legs
    stance = samples.any_stance
    if not stance.any():
        raise ValueError("the orbit has no stance phase")
    i0, i1 = int(np.argmax(stance)), int(len(stance) - np.argmax(stance[::-1]) - 1)
    sel = slice(i0, i1 + 1)
    x1 = np.mean([samples.extension[l][sel] - params[f"rest_length_{l}"] for l in legs], axis=0)
    rate = np.mean([samples.extension_rate[l][sel] for l in legs], axis=0)
    t = samples.t[sel]
    keep = np.concatenate([[True], np.diff(t) > 0])   # a segment's end and the next one's start coincide
    return resample_arc(t[keep], x1[keep], rate[keep] / omega_ss)
