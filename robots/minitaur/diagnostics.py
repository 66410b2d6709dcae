"""Physical facts of a Minitaur trajectory: contact forces, friction needed, attitude, energies.

:func:`diagnostics` is the Model's diagnostics; :func:`rpy`, :func:`normalised_q`,
:func:`kinetic_energy` and :func:`mechanical_energy` are the numeric helpers the studies share
(the orbit sampler, the simulate job). They take the robot, ``h``: a
:class:`robots.minitaur.robot.MinitaurRobot` (or the :class:`robots.minitaur.hybrid.MinitaurHybrid`
that holds it).
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np
import pinocchio as pin

from robots.minitaur.ground import SLIDING_RATIO
from robots.minitaur.modes import mode_sets
from robots.minitaur.robot import MinitaurRobot

#: Friction needed is judged where the toe's normal force is at least this fraction of the
#: robot's weight (3 N): near touchdown and liftoff the normal force passes through 0 while the
#: tangential force does not, so the plain ratio is unbounded there (reported separately).
NORMAL_FORCE_FLOOR = 0.05
#: Sliding toes of the rigid Coulomb ground are on the cone (utilisation 1 to ~1e-12, or
#: 1 - (SLIP_REGULARISATION / slip speed)^2 / 2): utilisation counts as within mu up to this.
UTILISATION_TOL = 1e-6


def rpy(quat_xyzw) -> tuple[float, float, float]:
    """Roll, pitch, yaw [rad] of the trunk quaternion (x, y, z, w), normalised first."""
    rot = pin.Quaternion(np.asarray(quat_xyzw) / np.linalg.norm(quat_xyzw)).toRotationMatrix()
    roll, pitch, yaw = pin.rpy.matrixToRpy(rot)
    return float(roll), float(pitch), float(yaw)


def sticking_phases_ending_in_slip(modes) -> set[tuple[int, str]]:
    """The (segment index, leg) pairs of the rigid Coulomb ground's sticking phases after which the
    toe slides: a toe labelled ``stick`` over consecutive segments ``modes[i]`` and ``slip`` or
    ``slip0`` in the segment right after. Its slip onset is either continuous (the ``slip_LEG``
    guard: |F_t| reaches mu F_n there by the law, utilisation 1 whatever the gait) or made by an
    event (a stance switch's torques, another toe's capture or touchdown: the force leaves the
    cone at the event). A phase that ends otherwise (liftoff, the trajectory's end) is not in the
    set."""
    from robots.minitaur.coulomb import SLIP, SLIP0, STICK, mode_labels

    marked: set[tuple[int, str]] = set()
    phase: dict[str, list[int]] = {}
    for i, mode in enumerate(modes):
        labels = mode_labels(mode)[0]
        for leg in list(phase):
            if labels.get(leg) != STICK:
                if labels.get(leg) in (SLIP, SLIP0):
                    marked.update((j, leg) for j in phase[leg])
                del phase[leg]
        for leg, lab in labels.items():
            if lab == STICK:
                phase.setdefault(leg, []).append(i)
    return marked


def diagnostics(h: MinitaurRobot, trajectory, params: Mapping[str, float]) -> dict:
    """Physical facts of one trajectory.

    ``contact`` (the admissibility of the ground, same keys for both contact models):
    ``model``, ``friction`` (mu), ``min_normal_force_N`` and ``min_normal_force_at`` (t, leg)
    (negative: the ground would have to pull), ``min_normal_impulse_Ns`` (the smallest toe impulse
    of the touchdown impacts; pinned and coulomb, the compliant ground has no impacts: None),
    ``max_friction_utilisation`` max |F_t| / (mu F_n) over stance samples whose normal force is at
    least NORMAL_FORCE_FLOOR of the weight (> 1: the orbit needs more friction than mu; the
    compliant law keeps it < 1), ``max_sticking_friction_utilisation`` the same over sticking toes
    only (coulomb: toes labelled ``stick``, a sliding toe's is 1 by the law; pinned: every stance
    toe; compliant: every stance toe, the law has no sticking), ``max_held_friction_utilisation``
    the same over the sticking phases after which the toe does not slide (coulomb: one that ends in
    a continuous slip onset reaches 1 there by the law, :func:`sticking_phases_ending_in_slip`; the
    other grounds: equal to the sticking one), ``sliding`` (per toe and interval, compliant only: where
    |u_t| > ground.SLIDING_RATIO v_s, friction within 1 % of the cone; coulomb: where the mode
    labels the toe ``slip``; the pinned toes cannot slide), ``max_creep_speed_m_s`` (compliant:
    the largest tangential toe speed while not sliding; coulomb: of a sticking toe, ~0), ``events_per_hop`` (events / apexes) and ``max_events_per_hop``,
    ``stick_preferred_events`` (coulomb: events whose outcome the stick preference of
    :func:`robots.contact._core.stick_preferred` chose among several consistent ones), ``admissible``
    (no pull beyond -1e-9 N and utilisation <= 1). These replace the former top-level
    ``min_normal_force`` and ``min_normal_force_at``.

    Also: the friction coefficient needed (max |tangential| / normal over the same samples;
    ``..._any_load``: over every positive one), liftoff reasons per event, trunk roll / pitch
    amplitudes, fore-aft speed (trunk, in the starting heading frame), yaw drift, apex heights
    (CoM, trunk, height marker), impact losses and simultaneous events.
    """
    p = np.array([params[n] for n in h.parameter_names])
    mu = float(params["friction"])
    floor = NORMAL_FORCE_FLOOR * h.params.total_mass_kg * h.params.gravity_m_s2
    compliant = h.contact == "compliant"
    coulomb = h.contact == "coulomb"
    slip_speed = float(params["slip_speed"]) if compliant else None
    mu_needed, mu_all, f_min, f_min_at, stick_needed, held_needed = 0.0, 0.0, math.inf, None, 0.0, 0.0
    creep, sliding, open_slides = 0.0, [], {}
    onsets = sticking_phases_ending_in_slip([seg.mode for seg in trajectory.segments]) if coulomb else set()
    for index, seg in enumerate(trajectory.segments):
        stance = mode_sets(seg.mode)[0]
        if not stance:
            for leg in list(open_slides):
                sliding.append(open_slides.pop(leg))
            continue
        labels = {}
        if coulomb:
            from robots.minitaur.coulomb import STICK, mode_labels
            labels = mode_labels(seg.mode)[0]
        sticking = {leg for leg in stance if not coulomb or labels.get(leg) == STICK}
        fn = h.mode_outputs(seg.mode)
        for t, x in zip(seg.t, seg.x):
            lam = h.unpack_outputs(seg.mode, fn(x, p))["lambda"]
            for leg, f in lam.items():
                if f[2] < f_min:
                    f_min, f_min_at = float(f[2]), (float(t), leg)
                ratio = float(np.hypot(f[0], f[1]) / f[2]) if f[2] > 0 else math.inf
                if f[2] > 0:
                    mu_all = max(mu_all, ratio)
                if f[2] >= floor:
                    mu_needed = max(mu_needed, ratio)
                    if leg in sticking:
                        stick_needed = max(stick_needed, ratio)
                        if (index, leg) not in onsets:
                            held_needed = max(held_needed, ratio)
            if compliant or coulomb:
                # a toe slides where the mode labels it so (coulomb) or where its tangential speed
                # passes SLIDING_RATIO v_s (compliant); elsewhere its speed is creep
                _, vel = h.toe_state(*h.split(x), list(stance))
                vel = np.asarray(vel)
                for j, leg in enumerate(stance):
                    speed = float(np.hypot(vel[0, j], vel[1, j]))
                    slides = (labels[leg] in ("slip", "slip0")) if coulomb else (speed > SLIDING_RATIO * slip_speed)
                    if slides:
                        span = open_slides.setdefault(leg, {"leg": leg, "start": float(t), "max_speed_m_s": 0.0})
                        span["end"] = float(t)
                        span["max_speed_m_s"] = max(span["max_speed_m_s"], speed)
                    else:
                        creep = max(creep, speed)
                        if leg in open_slides:
                            sliding.append(open_slides.pop(leg))
        for leg in list(open_slides):
            if leg not in stance:
                sliding.append(open_slides.pop(leg))
    sliding += list(open_slides.values())
    impulses, preferred = [], None
    if coulomb:
        from robots.minitaur.coulomb import PREFERRED, event_impulses
        preferred = sum(1 for e in trajectory.events if e.guard.endswith(" " + PREFERRED))
        for e in trajectory.events:
            impulses += [float(imp[2]) for _, imp in event_impulses(h, e, p)]
    elif not compliant:
        for e in trajectory.events:
            if e.guard.startswith("touchdown_"):
                legs_after = mode_sets(e.next_mode)[0] if e.next_mode else ()
                if legs_after:
                    q, v = e.state_before[: h.nq], e.state_before[h.nq:]
                    _, imp = h.impulse_function(legs_after)(q, v)
                    impulses += [float(z) for z in np.asarray(imp).reshape(-1)[2::3]]
    apex_count = sum(1 for e in trajectory.events if e.guard == "apex")
    per_hop, count = [], 0
    for e in trajectory.events:
        count += 1
        if e.guard == "apex":
            per_hop.append(count)
            count = 0
    if count:
        per_hop.append(count)
    contact = {
        "model": h.contact,
        "friction": mu,
        "min_normal_force_N": f_min if math.isfinite(f_min) else None,
        "min_normal_force_at": f_min_at,
        "min_normal_impulse_Ns": min(impulses) if impulses else None,
        "max_friction_utilisation": mu_needed / mu,
        "max_sticking_friction_utilisation": stick_needed / mu,
        "max_held_friction_utilisation": held_needed / mu,
        "sliding": sliding,
        "max_creep_speed_m_s": creep if (compliant or coulomb) else None,
        "events_per_hop": len(trajectory.events) / apex_count if apex_count else float(len(trajectory.events)),
        "max_events_per_hop": max(per_hop) if per_hop else 0,
        # coulomb: events whose outcome the stick preference chose among several consistent ones
        "stick_preferred_events": preferred,
    }
    contact["admissible"] = bool((contact["min_normal_force_N"] is None or contact["min_normal_force_N"] >= -1e-9)
                                 and (contact["min_normal_impulse_Ns"] is None or contact["min_normal_impulse_Ns"] >= -1e-9)
                                 and contact["max_friction_utilisation"] <= 1.0 + UTILISATION_TOL)
    liftoffs = [{"time": e.time, "leg": e.guard.split(" ")[0].rsplit("_", 1)[1],
                 "reason": ("normal force" if e.guard.startswith("liftoff_force") or coulomb
                            else "extension at rest length")}
                for e in trajectory.events if e.guard.startswith("liftoff_")]
    touchdowns = [e for e in trajectory.events if e.guard.startswith("touchdown_")]
    losses = [kinetic_energy(h, e.state_before) - kinetic_energy(h, e.state_after) for e in touchdowns]
    xs = trajectory.x
    angles = np.array([rpy(x[3:7]) for x in xs])
    yaw0 = angles[0, 2]
    t = trajectory.t
    dx = xs[-1, :2] - xs[0, :2]
    forward = math.cos(yaw0) * dx[0] + math.sin(yaw0) * dx[1]
    apexes = [e for e in trajectory.events if e.guard == "apex"]
    marker = h.pin_model.getFrameId("height_marker")
    data = h.pin_model.createData()

    def heights(x):
        q = normalised_q(h, x)
        pin.framesForwardKinematics(h.pin_model, data, q)
        return {"com": float(pin.centerOfMass(h.pin_model, data, q)[2]), "trunk": float(q[2]),
                "marker": float(data.oMf[marker].translation[2])}

    return {
        "contact": contact,
        "friction_coefficient_needed": mu_needed,
        "friction_coefficient_needed_any_load": mu_all,
        "ground_must_pull": bool(f_min < -1e-9),
        "liftoffs": liftoffs,
        "impact_losses_J": losses,
        "simultaneous_events": sum(1 for e in trajectory.events if e.simultaneous),
        "roll_amplitude": float(np.ptp(angles[:, 0])), "pitch_amplitude": float(np.ptp(angles[:, 1])),
        "max_abs_roll": float(np.max(np.abs(angles[:, 0]))), "max_abs_pitch": float(np.max(np.abs(angles[:, 1]))),
        "fore_aft_speed": float(forward / (t[-1] - t[0])) if t[-1] > t[0] else 0.0,
        "yaw_drift": float(np.unwrap(angles[:, 2])[-1] - yaw0),
        "apex_heights": [heights(e.state_before) for e in apexes],
        "status": trajectory.status, "reason": trajectory.reason,
    }


def normalised_q(h: MinitaurRobot, x) -> np.ndarray:
    """The configuration part of the state x with its quaternion normalised."""
    q = np.array(x[: h.nq], dtype=float)
    q[3:7] /= np.linalg.norm(q[3:7])
    return q


def kinetic_energy(h: MinitaurRobot, x) -> float:
    """Kinetic energy [J] of the state x (Pinocchio's computeKineticEnergy)."""
    data = h.pin_model.createData()
    return float(pin.computeKineticEnergy(h.pin_model, data, normalised_q(h, x), np.asarray(x[h.nq:])))


def mechanical_energy(h: MinitaurRobot, x) -> float:
    """Kinetic + potential energy [J] (Pinocchio's computeKineticEnergy / computePotentialEnergy)."""
    data = h.pin_model.createData()
    q = normalised_q(h, x)
    return float(pin.computeKineticEnergy(h.pin_model, data, q, np.asarray(x[h.nq:]))
                 + pin.computePotentialEnergy(h.pin_model, data, q))
