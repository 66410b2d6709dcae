"""The Minitaur (three legs or four) as a :class:`stability.system.HybridSystem`, and its Model.

This module assembles; the pieces have one module each:

* :mod:`robots.minitaur.robot` - :class:`~robots.minitaur.robot.MinitaurRobot`, the immutable
  robot (Pinocchio model, parameters, gait, calibration) and its closed-loop dynamics per contact
  set; the state x = (q, v) and the parameter table are described there.
* :mod:`robots.minitaur.modes` - mode names, guards, resets (impacts), the HybridSystem.
* :mod:`robots.minitaur.section` - the apex section in reduced coordinates.
* :mod:`robots.minitaur.diagnostics` - physical facts of a trajectory, energies, roll-pitch-yaw.

:func:`build_hybrid` returns a :class:`MinitaurHybrid`: the robot with its system and section,
all built before it returns. :func:`model` makes the :class:`robots.model.Model` the registry
and the studies use.

What it does at the paper's parameters (vertical gait, kst = 6.5, start dropped from 2 cm;
tests/minitaur/test_minitaur_hybrid.py):

* ``template`` calibration: no hop. A leg's stiffness is k_ss / 3 = 500 N/m, so even the static
  sag mu_r g / k_ss = 4.0 cm exceeds the stroke of the shortened diagonal leg LB
  (0.138 - 0.100 m): the first landing folds LB fully (``leg_range``) ~50 ms after touchdown.
  The same happens at kst = 5.5 and 7.5, and for the fore-aft gait.
* ``voltage`` calibration: a steady pronk (period ~0.25 s, CoM apex 0.187 m, height marker
  0.257 m), touchdowns staggered RB -> LB -> LF, liftoffs LB (normal force), RB (extension),
  LF (normal force); the normal force is negative right after touchdown (the AD term pulls), and
  the rigid no-slip toes need large lateral forces (see the diagnostics).

The Model (:func:`model`): parameters are the gait's scalars with units (``kst``,
``software_damping``, ``software_spring``, ``robot_mass``, ``rest_length_<leg>``,
``touchdown_angle_<leg>``, ``liftoff_angle_<leg>``, SDK angle gains, ``tip_over_limit``), so
``--set kst=6.5`` works. ``robot_mass`` is the controller's mu_r only; the rigid-body model's mass
is the parameter file's (6.173 kg). Section = apex in flight, in reduced coordinates (see
:func:`robots.minitaur.section.apex_section`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Mapping

import casadi as ca
import numpy as np

from robots.minitaur import casadi_dynamics as cd
from robots.minitaur.diagnostics import diagnostics
from robots.minitaur.gaits import DEFAULT, Gait, gait_document, load_gait
from robots.minitaur.coulomb import coulomb_hybrid_system
from robots.minitaur.modes import compliant_hybrid_system, hybrid_system
from robots.minitaur.parameters import MinitaurParameters, load_parameters
from robots.minitaur.robot import CONTACT_MODELS, DEFAULT_CONTACT, DEFAULT_GAIT, MinitaurRobot, build_robot
from robots.minitaur.section import apex_section
from robots.minitaur.statics import static_pose
from robots.minitaur.skeleton import skeleton
from robots.minitaur.trajectory import plot_panels, trajectory_columns
from robots.minitaur.pinocchio_model import leg_name
from robots.model import Model, ModelOption, Perturbation, SolvePolicy
from stability.poincare import DEFAULT_INTEGRATOR
from stability.system import HybridSystem, Section

START_CLEARANCE = 0.02   #: m, the start pose's toes above the ground (a small drop)
#: The force calibration when none is given: the SDK's Open Loop function "uses voltage control"
#: (paper, Appendix A); under "template" the legs fold at the paper's gains.
DEFAULT_CALIBRATION = "voltage"
#: Hops the robot is simulated from its start pose before its last apex seeds Newton.
SETTLING_HOPS = 20

#: CVODES settings for the robot's map. Central differences with step h of a map computed to
#: tolerance tol carry an error ~ tol / h + h^2 |d3P/dz3|: with tol = 1e-12 and h = 1e-5 that is
#: ~1e-7, small enough to compare multipliers to ~1e-6; tol = 1e-10 would leave ~1e-5.
ROBOT_INTEGRATOR = {**DEFAULT_INTEGRATOR, "abstol": 1e-12, "reltol": 1e-12, "max_num_steps": 50000}

#: How the robot's orbits are found and checked (the jobs read this; see robots.model.SolvePolicy).
SOLVE_POLICY = SolvePolicy(
    settle_returns=SETTLING_HOPS, scan_fallback=False, newton_tol=1e-11,
    # the map by the variational equations (stability.variational): an exact Jacobian for ~5 map
    # values instead of ~33-54 with CVODES' sensitivities (BENCHMARKS.md), at the same tolerances
    integrator="variational", integrator_options=ROBOT_INTEGRATOR,
    fd_step=1e-5, decay_hops=25, decay_perturbation=1e-3, diagnostic_points=400,
    # pinned: 7-9 events a hop; compliant: ~12-15 (touchdown, sensed stance switch, swing switch and
    # liftoff per leg, apex); more than 40 in one hop is chatter (a Zeno execution), a failure
    max_events_per_return=40,
    continuation_method="natural", continuation_step=0.25,
    description=f"settling {SETTLING_HOPS} hops from the start pose, then Newton with the exact Jacobian and "
                f"the cross-checks (a few minutes)")


#: The compliant ground is stiff (contact time constants ~1e-4 s): its maps integrate with BDF and
#: Newton iterations instead of Adams. Measured (Dec 2026): the map's value then agrees with the
#: event-driven simulation to 4e-10 and costs 0.12 s a hop; its exact Jacobian (CVODES forward
#: sensitivities) fails on some stance segments (CV_CONV_FAILURE / CV_TOO_MUCH_WORK), an open item.
COMPLIANT_INTEGRATOR = {**ROBOT_INTEGRATOR, "max_num_steps": 200000, "linear_multistep_method": "bdf",
                        "nonlinear_solver_iteration": "newton"}
#: Its maps stay on CVODES: an explicit Runge-Kutta method would take steps of the contact's time
#: constants.
COMPLIANT_SOLVE_POLICY = replace(SOLVE_POLICY, integrator="cvodes", integrator_options=COMPLIANT_INTEGRATOR)


def _missing_leg(text: str):
    return None if text.lower() == "none" else leg_name(text)


#: m, the largest |com_offset|: the trunk box's mass centre then moves 9.7 cm (of its 17 cm half
#: length); the paper says only that the robot is heavier at the rear, so sweeps stay within it.
COM_OFFSET_MAX_M = 0.05


def check_com_offset(text) -> float:
    """``text`` as a CoM offset in m within +-COM_OFFSET_MAX_M; ValueError naming it."""
    try:
        value = float(text)
    except (TypeError, ValueError):
        value = math.nan
    if not (math.isfinite(value) and abs(value) <= COM_OFFSET_MAX_M):
        raise ValueError(f"com_offset = {text!r}: expected a length in m within +-{COM_OFFSET_MAX_M} m")
    return value


def with_com_offset(params: MinitaurParameters, com_offset_m: float) -> MinitaurParameters:
    """``params`` with the whole robot's centre of mass moved ``com_offset_m`` forward (negative:
    rearward, the paper's "heavier at the rear"), by moving the trunk box's mass centre by
    com_offset_m x total mass / box mass (the legs, plates and motors stay; the CoM of the
    intact robot at any pose moves by exactly com_offset_m; the missing leg's welded links are
    the robot's own and move nothing)."""
    com_offset_m = check_com_offset(com_offset_m)
    shift = com_offset_m * params.total_mass_kg / params.trunk_box_mass_kg
    return replace(params, trunk_mass_offset_x_m=params.trunk_mass_offset_x_m + shift)


#: The Minitaur's build options (``tripedal ... --gait G --calibration C --missing-leg L``).
OPTIONS = (
    ModelOption("gait", "tripedal-vertical (default), tripedal-fore-aft, quadrupedal-fore-aft, or a gait file",
                DEFAULT_GAIT),
    ModelOption("calibration", f"how u_j becomes a leg force (default: the gait file's, else {DEFAULT_CALIBRATION})",
                DEFAULT, choices=("voltage", "template")),
    ModelOption("missing_leg", "LF, LB, RF, RB or none (default: the gait's)", DEFAULT, parse=_missing_leg),
    ModelOption("com_offset", f"m: the robot's centre of mass moved forward (negative: rearward) by moving the "
                f"trunk's mass, within +-{COM_OFFSET_MAX_M} m (default 0: the symmetric estimate)", 0.0,
                parse=check_com_offset),
    ModelOption("contact", f"the ground: coulomb (rigid one-sided toes, Coulomb friction mu = friction, frictional "
                f"impacts; the stick/slip/leave set solved at every event; default), compliant (one-sided "
                f"Hunt-Crossley normal force, regularised Coulomb friction) or pinned (bilateral no-slip toes, "
                f"an idealisation: the paper's rigid model); under compliant and coulomb the controller's stance "
                f"is sensed from leg compression (default: the gait file's [model] contact, else {DEFAULT_CONTACT})",
                DEFAULT, choices=CONTACT_MODELS),
)


@dataclass(frozen=True, eq=False)
class MinitaurHybrid:
    """The robot's hybrid system and section with the robot they are built from, immutable.

    ``robot`` is the :class:`MinitaurRobot`; ``system`` and ``section`` are built from it by
    :func:`build_hybrid` before this object exists. Any other attribute is the robot's
    (``h.pin_model``, ``h.legs``, ``h.params``, ``h.toe_state``, ``h.mode_outputs``, ...): the
    studies reach them as ``model.details.<name>``, and the helpers of diagnostics, section and
    :func:`pose_state` take either object.
    """

    robot: MinitaurRobot
    system: HybridSystem
    section: Section

    def __getattr__(self, name):
        # Called only for names the bundle lacks. Private names and ``robot`` itself are refused
        # so that a half-built object (copy, pickle) raises AttributeError instead of recursing.
        if name.startswith("_") or name == "robot":
            raise AttributeError(name)
        return getattr(self.robot, name)


# ----------------------------------------------------------------------------------------------
# Builders


def build_hybrid(gait=DEFAULT_GAIT, calibration: str = DEFAULT_CALIBRATION, missing_leg=DEFAULT, *,
                 params: MinitaurParameters | None = None, phase: str = "deflection",
                 contact: str = DEFAULT_CONTACT) -> MinitaurHybrid:
    """The robot's :class:`MinitaurHybrid` (system, section and shared pieces) for one gait."""
    robot = build_robot(gait, calibration, missing_leg, params=params, phase=phase, contact=contact)
    if contact == "coulomb":
        system = coulomb_hybrid_system(robot)
    else:
        system = compliant_hybrid_system(robot) if contact == "compliant" else hybrid_system(robot)
    return MinitaurHybrid(robot, system, apex_section(robot))


def pose_state(h: MinitaurRobot, params: Mapping[str, float], clearance: float = START_CLEARANCE) -> np.ndarray:
    """Full state (q, 0): the gait's quasi-static three- (four-) legged pose raised by ``clearance``.

    Legs at their rest lengths rho_j and touchdown angles theta_td (robots.minitaur.statics);
    the trunk's roll and pitch put every toe in one horizontal plane, ``clearance`` m above the
    ground; zero velocity (so it is an apex: CoM z' = 0).
    """
    angles = {leg: params[f"touchdown_angle_{leg}"] for leg in h.legs}
    lengths = {leg: params[f"rest_length_{leg}"] for leg in h.legs}
    pose = static_pose(h.pin_model, h.params, angles, lengths, h.legs)
    q = pose.q.copy()
    q[2] += clearance
    return np.concatenate([q, np.zeros(h.nv)])


@lru_cache(maxsize=None)
def _cached_hybrid(gait, calibration, missing_leg, contact=DEFAULT_CONTACT, com_offset=0.0) -> MinitaurHybrid:
    params = with_com_offset(load_parameters(), com_offset) if com_offset else None
    return build_hybrid(gait, calibration, missing_leg, contact=contact, params=params)


def hybrid_of(model: Model) -> MinitaurHybrid:
    """The :class:`MinitaurHybrid` a Minitaur :class:`Model` was built from (from its options):
    for the jobs that need the robot's own data (the orbit sampler, energetics, the CSV)."""
    return _cached_hybrid(**{o.name: model.options.get(o.name, o.default) for o in OPTIONS})


def model(gait: str = DEFAULT_GAIT, calibration=DEFAULT, missing_leg=DEFAULT, contact=DEFAULT,
          com_offset: float = 0.0) -> Model:
    """The Minitaur as a :class:`robots.model.Model` (name "minitaur").

    ``start``: the gait's quasi-static pose (legs at rest length and theta_td, toes coplanar and
    level) dropped from START_CLEARANCE = 2 cm, at rest (an apex). The three toes then touch down
    together: the first landing is a simultaneous event (reported). ``initial_guess``: the same
    pose at the template's closed-form apex deflection (mu k_t / c)^2 / (2 g) above the ground
    (robots.templates.hopper.literal_form_apex with c = 2 beta_s mu_r omega_ss).
    """
    loaded = gait if isinstance(gait, Gait) else load_gait(gait)
    if missing_leg is DEFAULT:
        # Record the leg actually missing, never the DEFAULT sentinel ("the gait file's"): reports,
        # CSV metadata and stored studies then say which leg the robot lacks. Mapping a gait to its
        # own missing leg gives the same gait, so both spellings share one built hybrid.
        missing_leg = loaded.missing_leg
    # likewise the calibration and the ground: the gait file's [model] table, else the defaults
    if calibration is DEFAULT:
        calibration = loaded.calibration or DEFAULT_CALIBRATION
    if contact is DEFAULT:
        contact = loaded.contact or DEFAULT_CONTACT
    com_offset = check_com_offset(com_offset)
    options = {"gait": gait, "calibration": calibration, "missing_leg": missing_leg, "contact": contact}
    if com_offset:   # recorded only when set: studies stored before the option resume unchanged
        options["com_offset"] = com_offset
    return model_from_hybrid(_cached_hybrid(gait, calibration, missing_leg, contact, com_offset), options)


def orbit_summary(fp, orbit, params) -> dict:
    """The robot's facts of one period: per-hop displacement and heading change (the section's lift
    starts at x = y = 0, heading 0; a period-k orbit's are means over its k hops), speeds, turning
    radius."""
    xf = orbit.final_state
    hops = getattr(fp, "returns", 1)                   # a period-k orbit spans k hops: per-hop means
    dpsi = float(2.0 * math.atan2(xf[5], xf[6]))       # swing-twist heading 2 atan2(qz, qw)
    step = math.hypot(xf[0], xf[1])
    return {"yaw_change_per_hop": dpsi / hops, "forward_displacement_per_hop": float(xf[0]) / hops,
            "lateral_drift_per_hop": float(xf[1]) / hops, "fore_aft_speed": float(xf[0] / fp.period),
            "lateral_speed": float(xf[1] / fp.period),
            "turning_radius": float(step / (2 * abs(math.sin(dpsi / 2)))) if abs(dpsi) > 1e-12 else None}


def model_from_hybrid(h: MinitaurHybrid, options: Mapping[str, object] | None = None) -> Model:
    """The :class:`Model` of an already built :class:`MinitaurHybrid` (see :func:`model`);
    ``options`` are the build options it records (default: the hybrid's own)."""
    if options is None:
        options = {"gait": h.gait.name, "calibration": h.calibration, "missing_leg": h.gait.missing_leg,
                   "contact": h.contact}
        if h.params.trunk_mass_offset_x_m:
            options["com_offset"] = h.params.trunk_mass_offset_x_m * h.params.trunk_box_mass_kg / h.params.total_mass_kg
    calibration = h.calibration
    sx, px = ca.SX.sym("x", h.system.nx), ca.SX.sym("p", h.system.np)
    project = ca.Function("project", [sx, px], [h.section.project(sx, px)])
    zs = ca.SX.sym("z", h.section.nz)
    lift = ca.Function("lift", [zs, px], [h.section.lift(zs, px)])
    com = cd.center_of_mass_function(h.pin_model)

    def vec(params):
        return np.array([params[n] for n in h.parameter_names])

    def start(params):
        return np.asarray(project(pose_state(h.robot, params), vec(params))).reshape(-1)

    def guess(params):
        omega = math.sqrt(params["software_spring"] / params["robot_mass"])
        speed = params["kst"] / (2.0 * params["software_damping"] * omega) if params["software_damping"] > 0 else 0.5
        height = min(max(speed**2 / (2 * h.params.gravity_m_s2), 0.005), 0.2)
        return np.asarray(project(pose_state(h.robot, params, height), vec(params))).reshape(-1)

    def apex_height(z, params):
        x = np.asarray(lift(z, vec(params))).reshape(-1)
        return float(np.asarray(com(x[: h.nq])).reshape(-1)[2])

    notes = (
        f"calibration = {calibration}: " + ("F_j = mu_r u_j / n (virtual leg = template)" if calibration == "template"
                                            else "u_j = SDK extension command -> duties -> motor model"),
        "AD phase: x1 = chi_bar - rho_bar, x2 = chi_bar'/omega_ss, cos = x2/|x| (template convention)",
        "apex_height = whole-robot CoM height (m); diagnostics also give the trunk and height-marker heights",
        "simultaneous touchdowns are resolved toe by toe (the engine marks them 'simultaneous')",
        {"compliant": "contact = compliant: one-sided Hunt-Crossley ground, regularised Coulomb friction "
                      "(robots.minitaur.ground); the controller's stance switch is sensed leg compression with hysteresis",
         "coulomb": "contact = coulomb: rigid one-sided toes with Coulomb friction; impacts and contact sets solved at "
                    "every event (robots.minitaur.coulomb); the controller's stance switch is sensed leg compression",
         "pinned": "contact = pinned: bilateral no-slip toes (an idealisation); friction only scores the friction needed",
         }[h.contact],
    )
    names = h.section.coordinate_names

    def unit(name, scale=1.0):
        return tuple(scale if n == name else 0.0 for n in names)
    mass = h.params.total_mass_kg
    perturbations = (   # issue 14 item 6: one apex coordinate at a time, and horizontal impulses
        Perturbation("apex_height", "m", "trunk (and so CoM) height at apex", unit("z"), 0.05),
        Perturbation("roll", "rad", "trunk tilt about the heading frame's x at apex (~ roll)", unit("tilt_x"), 0.3),
        Perturbation("pitch", "rad", "trunk tilt about the heading frame's y at apex (~ pitch)", unit("tilt_y"), 0.3),
        Perturbation("fore_aft_speed", "m/s", "trunk (and CoM) velocity forward at apex", unit("vx_heading"), 0.5),
        Perturbation("impulse_fore_aft", "N s", "a horizontal impulse forward on the whole robot at its CoM "
                     f"(every body's velocity changed by P / m, m = {mass:.4g} kg; joint rates unchanged)",
                     unit("vx_heading", 1.0 / mass), 3.0),
        Perturbation("impulse_sideways", "N s", "a horizontal impulse to the left on the whole robot at its CoM "
                     f"(every body's velocity changed by P / m, m = {mass:.4g} kg; joint rates unchanged)",
                     unit("vy_heading", 1.0 / mass), 3.0),
    )
    return Model(name="minitaur", system=h.system, section=h.section, parameters=h.parameters, perturbations=perturbations,
                 initial_guess=guess, start=start, apex_height=apex_height,
                 diagnostics=lambda traj, params: diagnostics(h.robot, traj, params), max_period=2.0, notes=notes,
                 options=dict(options), solve=COMPLIANT_SOLVE_POLICY if h.contact == "compliant" else SOLVE_POLICY,
                 orbit_summary=orbit_summary,
                 trajectory_columns=trajectory_columns(h), plot_panels=plot_panels(h.legs),
                 skeleton=skeleton(h.pin_model, h.params), motor_power=True,
                 gait_file=lambda params, source, description: gait_document(
                     h.gait, params, {p.name: p.unit for p in h.parameters}, source=source,
                     calibration=h.calibration, contact=h.contact, description=description))

