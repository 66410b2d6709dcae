"""The robot's constraints for ``tripedal optimize minitaur`` (issue 13): contact admissibility,
hardware limits and the fore-aft speed, each a number of one sampled period of the orbit
(:func:`studies.analysis.orbit_objectives.period_facts` and ``period_contact``, shared with the objective) or of the
parameters, as :class:`stability.optimize.NumericConstraint` for the reduced NLP (feasible where
>= 0; differentiated by central differences of exact orbits).

Each value is scaled to order 1 in a stated unit:

* ``normal_force``: the least normal force of any stance toe over the period, over the weight,
  min F_n / (m g) >= 0 (the ground may not pull; the pinned ground does on the paper's gaits).
* ``normal_impulse``: the least normal impulse of a toe at the touchdown impacts, over
  m * (1 m/s), >= 0 (pinned and coulomb; the compliant ground has no impacts: no constraint).
* ``friction``: (1 - margin) - max |F_t| / (mu F_n) over the *sticking* toes' stance samples
  whose normal force is at least :data:`robots.minitaur.diagnostics.NORMAL_FORCE_FLOOR` of the
  weight (near liftoff F_n -> 0 and the ratio says nothing; coulomb: toes labelled stick, a
  sliding one is at the cone by its law; pinned: every stance toe), >= 0. A sticking phase after
  which the toe slides is left out (``--allow-slip``; without it such a sequence is refused): the
  held sequence has the toe slide there anyway, and a continuous onset reaches utilisation 1 by the
  law, whatever the gait, so counting it made every gait with a stick-to-slip transition
  infeasible by the margin (-0.1 on the period-2 orbit at mu 0.8, S = 6.5 mm, Dec 24 2026).
* ``reach``: the 5-bar's reach, min over legs and samples of min(r - r_min, r_max - r) / 1 cm
  >= 0 (r the leg extension, [r_min, r_max] = [l2 - l1, l2 + l1]).
* ``current``: the motor current, (I_max - max |I|) / I_max >= 0 over every motor and sample,
  I_max the saturation table's last current (60 A, motor.py: the torque is flat beyond it).
* ``static_margin``: the quasi-static touchdown pose's stability margin (rest lengths, touchdown
  angles; :func:`robots.minitaur.statics.support_margin`) / 1 cm >= 0 (three-legged models).
* ``speed``: ``--speed-min V``: (|v| - V) / V >= 0; ``--speed V``: (|v| - V) / V = 0, v the
  fore-aft speed of the trunk (m/s, the apex heading frame).

Not every one applies on every ground (:func:`not_applied` says why, the report lists them):
the one-sided grounds enforce the normal-force and impulse bounds by their laws. On ``coulomb``
a toe lifts off where its normal force reaches 0 and its touchdown impulses are >= 0 by the
impact law, so min F_n is 0 at every liftoff (6e-16 of the weight measured at mu = 3, S = 6.5
mm, Dec 24 2026) and the least impulse is that of the gentlest touchdown (8.7e-7 there): both sit
at their bound with no useful gradient, and an interior-point solve with a constraint pinned at
its bound takes tiny steps (kst moved 0.003 an iteration in that run). Their real content, a
toe about to lift off or a touchdown about to graze, is a sequence edge, which the reduced NLP's
own constraints (unfired guards, transversality) hold. On ``compliant`` the force law is >= 0
and there are no impacts. So ``normal_force`` applies on ``pinned`` only and ``normal_impulse``
on ``pinned`` only.

Whether a toe may slide is a property of the held mode sequence: without ``allow_slip`` a start
orbit with a sliding segment is refused (:func:`slip_segments`) and so is a sequence switch into
one (:func:`refuse_slip`).
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from robots.model import Model
from stability.optimize import NumericConstraint
from studies.analysis.orbit_objectives import period_contact, period_facts

#: --friction-margin's default: sticking toes use at most 90 % of the friction cone.
DEFAULT_FRICTION_MARGIN = 0.1
#: the constraints :func:`robot_constraints` builds by default (``--constraints``), in this order
CONTACT_AND_HARDWARE = ("normal_force", "normal_impulse", "friction", "reach", "current", "static_margin")
#: m, the unit of the reach and static-margin constraints
LENGTH_UNIT_M = 0.01
#: m/s, the unit of the impulse constraint's velocity (impulse / (m * 1 m/s))
IMPULSE_SPEED_M_S = 1.0


def not_applied(model: Model, name: str) -> str | None:
    """Why the constraint ``name`` is not built for ``model`` (its ground, its legs), or None."""
    h = _robot(model)
    if name == "normal_force" and h.contact != "pinned":
        return (f"the {h.contact} ground's law keeps F_n >= 0 (a toe lifts off where F_n reaches 0, so min F_n "
                f"is 0 at every liftoff); a liftoff about to happen is a sequence edge")
    if name == "normal_impulse" and h.contact == "coulomb":
        return ("the coulomb impact law gives impulses >= 0; a touchdown about to graze (impulse -> 0) is a "
                "sequence edge")
    if name == "normal_impulse" and h.contact == "compliant":
        return "no impacts on the compliant ground"
    if name == "static_margin" and len(h.legs) != 3:
        return "the margin of a triangle of stance toes (statics): three-legged models only"
    return None


def _robot(model: Model):
    from robots.minitaur.hybrid import hybrid_of

    return hybrid_of(model)


def _weight(model: Model) -> float:
    h = _robot(model)
    return h.params.total_mass_kg * h.params.gravity_m_s2


def slip_segments(sequence) -> list[str]:
    """The modes of a sequence in which a toe slides (coulomb labels slip or slip0)."""
    from robots.minitaur.coulomb import STICK, mode_labels

    return [tr.mode for tr in sequence.transitions if "/" in tr.mode
            and any(label != STICK for label in mode_labels(tr.mode)[0].values())]


def refuse_slip(sequence) -> str | None:
    """``refuse_sequence`` for the following solver: the reason a sequence with sliding toes is
    refused, or None."""
    modes = slip_segments(sequence)
    return (f"a toe slides in {', '.join(sorted(set(modes)))} (--allow-slip permits it)") if modes else None


def _static_margin_m(model: Model, at: Mapping[str, float]) -> float:
    from robots.minitaur.controller import canonical_angle_sign
    from robots.minitaur.pinocchio_model import active_legs
    from robots.minitaur.statics import static_pose, support_margin

    h = _robot(model)
    legs = active_legs(h.pin_model)
    sign = -1.0 if canonical_angle_sign(h.gait.angle_sign) == "toe-aft" else 1.0
    pose = static_pose(h.pin_model, h.params, {leg: sign * at[f"touchdown_angle_{leg}"] for leg in legs},
                       {leg: at[f"rest_length_{leg}"] for leg in legs}, legs)
    return support_margin(pose)


def _values(model: Model, params: Mapping[str, float], keep: float, returns: int = 1) -> dict:
    """name -> (label, description, value(z, p)); ``keep`` = 1 - the friction margin; ``returns``
    = k: a period-k orbit's k returns sampled."""
    h = _robot(model)
    weight = _weight(model)
    r_min, r_max = h.params.min_extension_m, h.params.max_extension_m
    from robots.minitaur.actuators import actuator_from_parameters

    i_max = float(actuator_from_parameters(h.params).saturation_current_A[-1])

    def contact(z, p):
        return period_contact(model, params, z, p, returns)

    def reach(z, p):
        ext = period_facts(model, params, z, p, returns)["samples"].extension
        return min(float(np.min(np.minimum(r - r_min, r_max - r))) for r in ext.values()) / LENGTH_UNIT_M

    def current(z, p):
        cur = period_facts(model, params, z, p, returns)["samples"].currents
        return (i_max - max(float(np.max(np.abs(c))) for c in cur.values())) / i_max

    def impulse(z, p):
        j = contact(z, p)["min_normal_impulse_Ns"]
        return math.nan if j is None else j / (h.params.total_mass_kg * IMPULSE_SPEED_M_S)

    def force(z, p):
        f = contact(z, p)["min_normal_force_N"]
        return math.nan if f is None else f / weight

    def friction(z, p):
        return keep - contact(z, p)["max_held_friction_utilisation"]

    def margin(z, p):
        at = {**dict(params), **dict(zip(model.system.parameter_names, np.asarray(p, float).tolist()))}
        return _static_margin_m(model, at) / LENGTH_UNIT_M

    mu = float(params["friction"])
    return {
        "normal_force": ("normal_force[min F_n >= 0]", "min F_n / (m g) over the stance toes and the period", force),
        "normal_impulse": ("normal_impulse[min >= 0]", "min toe normal impulse at touchdown / (m * 1 m/s)", impulse),
        "friction": (f"friction[sticking |F_t| / (mu F_n) <= {keep:g}]",
                     f"{keep:g} - max |F_t| / ({mu:g} F_n) over the sticking toes' loaded samples, but for "
                     f"the sticking phases after which the toe slides", friction),
        "reach": ("reach[5-bar]", f"min over legs and samples of min(r - {r_min:.4g} m, {r_max:.4g} m - r) / 1 cm",
                  reach),
        "current": ("current[|I| <= I_max]", f"({i_max:g} A - max |I|) / {i_max:g} A over every motor and sample",
                    current),
        "static_margin": ("static_margin[touchdown pose]", "the touchdown pose's static stability margin / 1 cm",
                          margin),
    }


def robot_constraints(model: Model, params: Mapping[str, float], *, names: Sequence[str] = CONTACT_AND_HARDWARE,
                      friction_margin: float = DEFAULT_FRICTION_MARGIN, speed_min: float | None = None,
                      speed: float | None = None, returns: int = 1) -> list[NumericConstraint]:
    """The named constraints (module docstring) that apply to ``model`` (:func:`not_applied`) and
    the speed's, for ``model`` at the settings
    ``params`` (``returns`` = k: of a period-k orbit, over its k returns); ValueError naming a bad
    option."""
    if not (isinstance(friction_margin, (int, float)) and 0 <= friction_margin < 1):
        raise ValueError(f"--friction-margin must be a number in [0, 1), got {friction_margin!r}")
    if speed_min is not None and speed is not None:
        raise ValueError(f"--speed-min {speed_min} and --speed {speed}: give one of the two")
    for label, v in (("--speed-min", speed_min), ("--speed", speed)):
        if v is not None and not (math.isfinite(v) and v > 0):
            raise ValueError(f"{label} must be a finite speed > 0 (m/s), got {v}")
    unknown = [n for n in names if n not in CONTACT_AND_HARDWARE]
    if unknown:
        raise ValueError(f"--constraints {', '.join(unknown)}: unknown; known: {', '.join(CONTACT_AND_HARDWARE)}")
    table = _values(model, params, 1.0 - friction_margin, returns)
    out = [NumericConstraint(*table[name]) for name in names if not_applied(model, name) is None]
    target = speed if speed is not None else speed_min
    if target is not None:
        def fore_aft(z, p, v=target):
            return (abs(period_facts(model, params, z, p, returns)["energetics"]["fore_aft_speed_m_s"]) - v) / v

        out.append(NumericConstraint(f"speed[|v| {'=' if speed is not None else '>='} {target:g} m/s]",
                                     f"(|v| - {target:g} m/s) / {target:g} m/s, v the fore-aft speed", fore_aft,
                                     equality=speed is not None))
    return out
