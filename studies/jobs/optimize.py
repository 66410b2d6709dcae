"""The optimisation study (``tripedal optimize``): the best gait near a model's orbit whose
Poincaré map has spectral radius <= rho_max, over the orbit's section state and the parameters
named ``--free``.

The start is the model's orbit at the given parameters, found as ``fixed-point`` finds it (with
its cross-checks). The NLP is :class:`stability.optimize.OrbitNLP` (P(z, p) = z, the spectral
radius of the exact Jacobian bounded by Jury's conditions or Stein's formulation,
``--spectral-constraint jury|stein|auto``, auto: Jury's for 1 or 2 section coordinates, Stein's
above; the start's mode sequence held, guards outside it unfired), or with ``--nlp reduced`` (the
default above 8 states: the robot) :class:`stability.reduced.ReducedOrbitNLP` over the free
parameters alone, Newton's orbit at each trial point, which ``--follow-sequences N`` carries
across up to N sequence changes; solved by IPOPT with one progress line per iteration. The free
parameters are bounded by what the model declares (nonnegative, positive: >= 0; minimum,
maximum) and by ``--bound NAME=LO:HI``.

Objectives: ``distance`` (generic, :func:`stability.optimize.distance_objective`: the nearest
gait in relative changes of the free parameters and of the section state) and whatever the
model offers in :attr:`robots.model.Model.objectives`; for the robot also ``heat``, ``power``,
``cot`` and ``speed`` (:mod:`studies.analysis.orbit_objectives`: numbers of a sampled period,
for the reduced NLP).

The robot's contact, hardware and speed constraints (``--constraints``, default all;
``--friction-margin``, ``--allow-slip``, ``--speed-min`` / ``--speed``;
:mod:`studies.analysis.orbit_constraints`) are numeric constraints of the reduced NLP; without
``--allow-slip`` a start orbit with a sliding toe is refused (:class:`InadmissibleStart`, exit 3)
and so is a sequence switch into one.

The optimum is then checked without the NLP (:func:`stability.optimize.verify_optimum`): Newton
along the model's own route at the optimum's parameters with the engine's cross-checks, the
ordinary multipliers against rho_max, ``returns`` returns simulated from the start's section
point; and the constraint's exact gradient against central differences of the other route's
exact Jacobians (:func:`stability.optimize.constraint_gradient_check`).

``--period K``: the orbit is period K (a fixed point of P^K, found as ``fixed-point --returns K``
finds it); the NLP holds its K-return sequence, and the following, the checks and the robot's
sampled numbers span the K returns.

Writes ``DIR/result.json`` and ``DIR/report.md``.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np

from robots.model import Model, ParameterError
from stability.map_value import MapError
from stability.simulate import SimulationError
from stability.optimize import (
    EXACT_MAX_STATES,
    RHO_SLACK,
    SPECTRAL_CONSTRAINTS,
    OrbitNLP,
    constraint_gradient_check,
    distance_objective,
    optimize_orbit,
    verify_optimum,
)
from stability.reduced import ReducedOrbitNLP, optimize_following_sequences, optimize_reduced, reduced_gradient_check
from studies.jobs.orbit import find_orbit
from studies.store import write_json, write_text

DEFAULT_RHO_MAX = 0.8
DEFAULT_RETURNS = 60
DEFAULT_MAX_ITER = 100
#: the robot's objectives (studies.analysis.orbit_objectives), named in the error when asked of
#: another model
ROBOT_ONLY = ("cot", "heat", "power", "speed")


def _distance(model: Model, params, fp, free, state_weight: float = 1.0):
    return distance_objective(fp.z, model.vector(params), free, state_weight=state_weight)


#: the generic objectives: name -> builder (model, params, start orbit, free indices, **options)
GENERIC_OBJECTIVES: dict[str, Callable] = {"distance": _distance}


def objectives_of(model: Model) -> dict[str, Callable]:
    """The generic objectives, the model's own, and for the robot its numeric ones (sampled
    periods: the reduced NLP only)."""
    out = {**GENERIC_OBJECTIVES, **dict(model.objectives)}
    if model.motor_power:
        from studies.analysis.orbit_objectives import robot_objectives

        out.update(robot_objectives())
    return out


def parse_bounds(items: Sequence[str] | None) -> dict[str, tuple[float, float]]:
    """``NAME=LO:HI`` items (LO or HI may be empty: unbounded) -> {name: (lo, hi)}; ValueError naming a bad one."""
    out = {}
    for item in items or []:
        name, sep, rng = item.partition("=")
        lo, sep2, hi = rng.partition(":")
        if not sep or not sep2 or not name.strip():
            raise ValueError(f"--bound expects NAME=LO:HI, got {item!r}")
        try:
            lo_v = float(lo) if lo.strip() else -math.inf
            hi_v = float(hi) if hi.strip() else math.inf
        except ValueError:
            raise ValueError(f"--bound {item!r}: LO and HI must be numbers") from None
        if math.isnan(lo_v) or math.isnan(hi_v) or not lo_v < hi_v:
            raise ValueError(f"--bound {item!r}: expected LO < HI, got {lo_v} and {hi_v}")
        out[name.strip()] = (lo_v, hi_v)
    return out


#: --nlp: the full NLP over (z, p_f) (stability.optimize), the reduced one over p_f with Newton's
#: orbit at each trial point (stability.reduced), or auto: full up to EXACT_MAX_STATES states,
#: reduced above (the robot, where the full NLP did not converge)
FORMULATIONS = ("full", "reduced", "auto")


def resolve_formulation(choice: str, nx: int, spectral_constraint: str = "auto",
                        second_derivatives: str = "auto") -> str:
    """"full" or "reduced" for ``--nlp choice``; ValueError naming a bad choice or a full-NLP
    option given with the reduced one."""
    if choice not in FORMULATIONS:
        raise ValueError(f"--nlp {choice!r}: expected one of {', '.join(FORMULATIONS)}")
    used = ("full" if nx <= EXACT_MAX_STATES else "reduced") if choice == "auto" else choice
    if used == "reduced" and spectral_constraint != "auto":
        raise ValueError(f"--spectral-constraint {spectral_constraint}: the reduced NLP bounds the spectral radius "
                         f"itself; Jury's and Stein's are the full NLP's (--nlp full)")
    if used == "reduced" and second_derivatives == "exact":
        raise ValueError("--second-derivatives exact: the reduced NLP differentiates exact orbits' values by "
                         "central differences; exact second derivatives are the full NLP's (--nlp full)")
    return used


def check_objective_nlp(objective: str, used: str) -> None:
    """The robot's sampled-period objectives have no CasADi expression: the reduced NLP only."""
    if objective in ROBOT_ONLY and used != "reduced":
        raise ValueError(f"--objective {objective}: a number of a sampled period, differentiated by the reduced "
                         f"NLP only (--nlp reduced or auto)")


def check_edge_margin(edge_margin: float, used: str) -> None:
    """``--edge-margin M``: a number in [0, 1), and only with the reduced NLP; ValueError naming it."""
    if not (isinstance(edge_margin, (int, float)) and 0 <= edge_margin < 1):
        raise ValueError(f"--edge-margin must be a number in [0, 1), got {edge_margin!r}")
    if edge_margin and used != "reduced":
        raise ValueError(f"--edge-margin {edge_margin:g}: the reduced NLP's (--nlp reduced); the full NLP holds "
                         f"its sequence-edge constraints at 0")


def check_follow(follow_sequences: int, used: str) -> None:
    """``--follow-sequences N``: an integer >= 0, and only with the reduced NLP; ValueError naming it."""
    if not (isinstance(follow_sequences, int) and follow_sequences >= 0):
        raise ValueError(f"--follow-sequences must be an integer >= 0, got {follow_sequences!r}")
    if follow_sequences and used != "reduced":
        raise ValueError(f"--follow-sequences {follow_sequences}: sequence switches are the reduced NLP's "
                         f"(--nlp reduced); the full NLP holds the start's sequence")


class InadmissibleStart(RuntimeError):
    """The start orbit breaks a rule the optimisation holds to (a toe slides without --allow-slip)."""


def is_robot(model: Model) -> bool:
    """The robot offers the sampled-period objectives and constraints (its motor powers)."""
    return bool(model.motor_power)


def check_constraints(model: Model, used: str, constraints: Sequence[str] | None, friction_margin: float,
                      allow_slip: bool, speed_min: float | None, speed: float | None) -> list[str]:
    """The robot constraints' names to build (``constraints`` None: the robot's default set, none
    for other models); ValueError naming an option given where it does not apply."""
    from studies.analysis.orbit_constraints import CONTACT_AND_HARDWARE, DEFAULT_FRICTION_MARGIN

    if not is_robot(model):
        given = [label for label, v in (("--constraints", constraints), ("--speed-min", speed_min),
                                        ("--speed", speed), ("--allow-slip", allow_slip or None),
                                        ("--friction-margin", None if friction_margin == DEFAULT_FRICTION_MARGIN
                                         else friction_margin)) if v]
        if given:
            raise ValueError(f"{', '.join(given)}: the robot's contact, hardware and speed constraints; "
                             f"{model.name} has none")
        return []
    names = list(CONTACT_AND_HARDWARE if constraints is None else [n for n in constraints if n != "none"])
    if constraints is not None and "none" in constraints and len(constraints) > 1:
        raise ValueError(f"--constraints {' '.join(constraints)}: 'none' stands alone")
    if len(set(names)) != len(names):
        raise ValueError(f"--constraints {' '.join(names)}: a name given twice")
    if (names or speed_min is not None or speed is not None) and used != "reduced":
        raise ValueError("the robot's contact, hardware and speed constraints are numbers of a sampled period, "
                         "taken by the reduced NLP only (--nlp reduced or auto; --constraints none to drop them)")
    return names


def check_spectral_constraint(choice: str) -> str:
    """``--spectral-constraint``'s value checked without a model (jury, stein or auto); ValueError naming it."""
    if choice not in SPECTRAL_CONSTRAINTS:
        raise ValueError(f"--spectral-constraint {choice!r}: expected one of {', '.join(SPECTRAL_CONSTRAINTS)}")
    return choice


def check_options(model: Model, params: Mapping[str, float], free: Sequence[str], rho_max: float,
                  objective: str = "distance", bounds: Mapping[str, tuple[float, float]] | None = None,
                  state_weight: float = 1.0, returns: int = DEFAULT_RETURNS,
                  max_iter: int = DEFAULT_MAX_ITER,
                  spectral_constraint: str = "auto", period: int = 1) -> tuple[list[int], list[tuple[float, float]]]:
    """(free parameter indices, their bounds) after checking every option: a ValueError (or the
    model's ParameterError) naming the bad one and its value. Runs before the start orbit and the
    NLP (the expensive parts), so Jury's asked for above 2 section coordinates fails here."""
    if not (isinstance(rho_max, (int, float)) and math.isfinite(rho_max) and rho_max > 0):
        raise ValueError(f"--max-spectral-radius must be a finite number > 0, got {rho_max}")
    known = objectives_of(model)
    if objective not in known:
        later = f" ({', '.join(ROBOT_ONLY)} are the robot's)" if objective in ROBOT_ONLY else ""
        raise ValueError(f"--objective {objective!r}: unknown for {model.name}; known: {', '.join(known)}{later}")
    if not (math.isfinite(state_weight) and state_weight >= 0):
        raise ValueError(f"--state-weight must be a finite number >= 0, got {state_weight}")
    if returns < 1:
        raise ValueError(f"--returns must be >= 1, got {returns}")
    if max_iter < 1:
        raise ValueError(f"--max-iter must be >= 1, got {max_iter}")
    if not (isinstance(period, int) and period >= 1):
        raise ValueError(f"--period must be an integer >= 1 (returns per period of the orbit), got {period!r}")
    if not free:
        raise ValueError("--free: name at least one parameter to optimise")
    check_spectral_constraint(spectral_constraint)
    if spectral_constraint == "jury" and model.section.nz > 2:
        raise ValueError(f"--spectral-constraint jury: Jury's conditions cover 1 and 2 section coordinates; "
                         f"{model.name}'s section has {model.section.nz} (use stein or auto)")
    names = model.system.parameter_names
    indices, out_bounds = [], []
    for name in free:
        try:
            p = model.parameter(name)
        except ParameterError as exc:
            raise ValueError(f"--free {name}: {exc}") from None
        if name not in names:
            raise ValueError(f"--free {name}: not a parameter of {model.name}'s equations")
        if p.boolean:
            raise ValueError(f"--free {name}: a switch (true/false), not a continuous parameter")
        if names.index(name) in indices:
            raise ValueError(f"--free {name}: given twice")
        indices.append(names.index(name))
        lo = 0.0 if (p.positive or p.nonnegative) else -math.inf
        lo = max(lo, p.minimum) if p.minimum is not None else lo
        hi = p.maximum if p.maximum is not None else math.inf
        user = (bounds or {}).get(name)
        if user is not None:
            lo, hi = max(lo, user[0]), min(hi, user[1])
            if not lo < hi:
                raise ValueError(f"--bound {name}={user[0]}:{user[1]}: outside what {name} may take")
            if not lo <= params[name] <= hi:
                raise ValueError(f"--bound {name}={user[0]}:{user[1]}: the start value {name} = {params[name]:g} "
                                 f"is outside it")
        out_bounds.append((lo, hi))
    for name in bounds or {}:
        if name not in free:
            raise ValueError(f"--bound {name}: not a --free parameter")
    return indices, out_bounds


def optimize_study(model: Model, params: Mapping[str, float], *, free: Sequence[str], rho_max: float = DEFAULT_RHO_MAX,
                   objective: str = "distance", bounds: Mapping[str, tuple[float, float]] | None = None,
                   state_weight: float = 1.0, returns: int = DEFAULT_RETURNS, max_iter: int = DEFAULT_MAX_ITER,
                   spectral_constraint: str = "auto", second_derivatives: str = "auto", formulation: str = "auto",
                   follow_sequences: int = 0, constraints: Sequence[str] | None = None,
                   friction_margin: float | None = None, allow_slip: bool = False, speed_min: float | None = None,
                   speed: float | None = None, edge_margin: float = 0.0, period: int = 1, orbit=None,
                   log: Callable[[str], None] | None = None) -> dict:
    """The study's result (module docstring). ``orbit``: the start's FixedPoint at ``params``
    instead of solving for one. ``constraints`` (robot: names of
    :data:`studies.analysis.orbit_constraints.CONTACT_AND_HARDWARE`, None its default: all of
    them), ``friction_margin``, ``allow_slip``, ``speed_min`` / ``speed``: the robot's numeric
    constraints (:mod:`studies.analysis.orbit_constraints`). Raises NoFixedPoint /
    SimulationError when there is no start orbit, InadmissibleStart when it slides without
    ``allow_slip``. ``edge_margin``: the reduced NLP's (stability.reduced), the sequence-edge
    constraints held at that fraction of their start values. ``period`` = k: a period-k orbit (a
    fixed point of P^k, as ``fixed-point --returns k``); the NLP, its following, its checks and the
    robot's sampled numbers then span k returns; an ``orbit`` given must have ``returns`` = k."""
    indices, box = check_options(model, params, free, rho_max, objective, bounds, state_weight, returns, max_iter,
                                 spectral_constraint, period)
    if orbit is not None and orbit.returns != period:
        raise ValueError(f"--period {period}: the orbit given is period {orbit.returns}")
    used = resolve_formulation(formulation, model.system.nx, spectral_constraint, second_derivatives)
    check_follow(follow_sequences, used)
    check_edge_margin(edge_margin, used)
    check_objective_nlp(objective, used)
    from studies.analysis.orbit_constraints import (
        DEFAULT_FRICTION_MARGIN,
        not_applied,
        refuse_slip,
        robot_constraints,
        slip_segments,
    )

    margin = DEFAULT_FRICTION_MARGIN if friction_margin is None else friction_margin
    names = check_constraints(model, used, constraints, margin, allow_slip, speed_min, speed)
    fp = orbit if orbit is not None else find_orbit(model, params, returns=period)
    extra = (robot_constraints(model, params, names=names, friction_margin=margin, speed_min=speed_min, speed=speed,
                               returns=period) if is_robot(model) else [])
    if is_robot(model) and not allow_slip and slip_segments(fp.sequence):
        raise InadmissibleStart(f"the start orbit's toes slide ({refuse_slip(fp.sequence)}); its sequence is "
                                f"{fp.sequence}")
    p0 = model.vector(params)
    options = {"state_weight": state_weight} if objective == "distance" else {}
    goal = objectives_of(model)[objective](model, params, fp, indices, **options)
    route = {"integrator": model.solve.integrator,
                 "integrator_options": None if model.solve.integrator_options is None
                 else dict(model.solve.integrator_options)}
    variational = route["integrator_options"] if route["integrator"] == "variational" else None
    switches: list[dict] = []
    start_values = np.zeros(0)
    if used == "reduced":
        nlp = ReducedOrbitNLP(model.system, model.section, fp.sequence, p0, fp.z, fp.durations, indices,
                              rho_max=rho_max, objective=goal, bounds=box, variational_options=variational,
                              constraints=extra, edge_margin=edge_margin)
        start_values = nlp.values_of(nlp.orbit(nlp.q0))[1]
        if follow_sequences:
            opt, switches, nlp = optimize_following_sequences(
                nlp, max_switches=follow_sequences, max_iter=max_iter, log=log, t_max=model.max_period,
                events_per_return=model.solve.max_events_per_return,
                refuse_sequence=None if (allow_slip or not is_robot(model)) else refuse_slip, **route)
        else:
            opt = optimize_reduced(nlp, max_iter=max_iter, log=log)
        try:
            gradient = reduced_gradient_check(nlp, opt.y)
        except MapError as exc:
            gradient = {"step": None, "route": "reduced", "max_rel_err": None, "error": str(exc)}
    else:
        nlp = OrbitNLP(model.system, model.section, fp.sequence, p0, fp.z, fp.durations, indices, rho_max=rho_max,
                       objective=goal, bounds=box, spectral_constraint=spectral_constraint,
                       second_derivatives=second_derivatives, variational_options=variational)
        opt = optimize_orbit(nlp, max_iter=max_iter, log=log)
        # the gradient is checked on the route the NLP does not use (stability.optimize.constraint_gradient_check)
        check_route = "variational" if nlp.second_derivatives == "exact" else "cvodes"
        try:
            gradient = constraint_gradient_check(nlp, opt.y, integrator=check_route,
                                                 integrator_options=variational if check_route == "variational" else None)
        except MapError as exc:    # IPOPT stopped where the other route's map fails (an infeasible end)
            gradient = {"step": None, "route": check_route, "max_rel_err": None, "error": str(exc)}
    check = (verify_optimum(model.system, model.section, opt, nlp.sequence, fp.z, rho_max=rho_max, returns=returns,
                            t_max=model.max_period, events_per_return=model.solve.max_events_per_return, **route)
             if opt.feasible else None)
    if check is not None and check.get("newton_ok"):
        at = {**dict(params), **{n: float(opt.parameters[i]) for n, i in zip(free, indices)}}
        check["from_start_pose"] = pose_check(model, at, check["z"], period=period)
    coords = model.section.coordinate_names
    gait_numbers = _gait_numbers(model, params, fp.z, p0, opt.z, opt.parameters, period) if is_robot(model) else None
    result = {
        "model": model.name, "options": {k: str(v) for k, v in model.options.items()},
        "objective": {"name": goal.name, "description": goal.description, "start": opt.objective_start,
                      "optimum": opt.objective},
        "max_spectral_radius": rho_max, "period_returns": period,
        "nlp": {"requested": formulation, "used": used,
                "variables": ("the free parameters, each trial point's orbit solved by Newton" if used == "reduced"
                              else "the section state and the free parameters, the fixed point an equality")},
        "second_derivatives": {"requested": second_derivatives, "used": nlp.second_derivatives,
                               "description": SECOND_DERIVATIVE_DESCRIPTIONS[
                                   "reduced" if used == "reduced" else nlp.second_derivatives].format(step=nlp.fd_step)},
        "spectral_constraint": {"requested": spectral_constraint, "used": opt.formulation,
                                "description": SPECTRAL_DESCRIPTIONS[opt.formulation],
                                "stein_certificate": _certificate(opt.certificate) if opt.formulation == "stein" else None,
                                "spectral_gap": opt.certificate.get("spectral_gap") if used == "reduced" else None},
        "status": opt.status, "feasible": opt.feasible, "binding": opt.binding,
        "near_active": opt.near_active,
        "mode_sequence": str(nlp.sequence), "mode_sequence_start": str(fp.sequence),
        "sequence_switches": switches if used == "reduced" and follow_sequences else [],
        "kept_solve": opt.cost.get("kept_solve") if used == "reduced" and follow_sequences else None,
        "solve_objectives": opt.cost.get("solve_objectives", []) if used == "reduced" and follow_sequences else [],
        "parameters_start": dict(params),
        "parameters_optimum": {**dict(params), **{n: float(opt.parameters[i]) for n, i in zip(free, indices)}},
        "free": [{"name": n, "unit": model.parameter(n).unit, "start": float(p0[i]), "optimum": float(opt.parameters[i]),
                  "change": float(opt.parameters[i] - p0[i]),
                  "relative_change": float((opt.parameters[i] - p0[i]) / p0[i]) if p0[i] else None,
                  "bounds": list(b), "bound_active": rec["active"]}
                 for n, i, b, rec in zip(free, indices, box, opt.bounds)],
        "section_start": dict(zip(coords, map(float, fp.z))),
        "section_optimum": dict(zip(coords, map(float, opt.z))),
        "spectral_radius_start": fp.max_abs_multiplier, "spectral_radius_optimum": opt.spectral_radius,
        "multipliers_start": [m.as_dict() for m in fp.multipliers],
        "multipliers_optimum": [m.as_dict() for m in opt.multipliers],
        "fixed_point_residual": opt.residual, "period_optimum_s": float(np.sum(opt.durations)),
        "start_checks": fp.checks, "constraints": opt.constraints, "iterations": opt.iterations, "cost": opt.cost,
        "constraint_gradient_check": {k: gradient[k] for k in ("step", "route", "max_rel_err", "dz_dq_max_rel_err", "error")
                                      if k in gradient},
        "verification": check,
        "numeric_constraints": [
            {"name": c.name, "description": c.description, "kind": "equality" if c.equality else "inequality >= 0",
             "start": float(start_values[len(start_values) - len(extra) + k]),
             "optimum": next(r["value"] for r in opt.constraints if r["name"] == c.name)}
            for k, c in enumerate(extra)],
        "constraints_not_applied": [{"name": n, "reason": not_applied(model, n)} for n in names
                                    if not_applied(model, n) is not None] if is_robot(model) else [],
        "friction_margin": margin if is_robot(model) else None, "allow_slip": bool(allow_slip),
        "edge_margin": float(edge_margin), "gait_numbers": gait_numbers,
        "not_covered": ["a guard outside the held mode sequence that crosses and comes back within a segment "
                        "(the unfired constraints are checked at segment ends; the simulation check finds it)",
                        "the robot's sampled-period constraints are minima over 200 samples a segment (a minimum "
                        "between samples is missed) and not smooth where the minimising toe or sample changes "
                        "(the central differences see one side)",
                        "the full NLP takes no numeric constraints (the robot's need the reduced one)"],
    }
    return result


#: the robot's numbers of a sampled period shown at the start and the optimum: key of
#: studies.analysis.cost_of_transport.energetics -> label
GAIT_NUMBERS = {"fore_aft_speed_m_s": "fore-aft speed (m/s)", "period_s": "period (s)",
                "sigma_physical": "specific resistance, physical", "sigma_paper": "specific resistance, paper's (eq. specific)",
                "joule_power_W": "Joule heat (W)", "physical_power_W": "physical power (W)",
                "energy_balance_rel_err": "energy balance, relative error"}


def _gait_numbers(model: Model, params, z0, p0, z, p, period: int = 1) -> dict:
    """GAIT_NUMBERS at the start orbit and at the optimum (each one sampled period of ``period``
    returns; a failure is recorded, not raised)."""
    from studies.analysis.orbit_objectives import period_facts

    out = {}
    for side, (zz, pp) in (("start", (z0, p0)), ("optimum", (z, p))):
        try:
            e = period_facts(model, params, zz, pp, period)["energetics"]
            out[side] = {k: e[k] for k in GAIT_NUMBERS}
        except (MapError, SimulationError, ValueError) as exc:
            out[side] = {"error": f"{type(exc).__name__}: {exc}"}
    return out


#: hops simulated from the model's start pose at the optimum's parameters (issue 13's check)
POSE_HOPS = 50
#: the last of them within this of the orbit (max over section coordinates, their units): it reaches the orbit
POSE_TOL = 1e-6


def pose_check(model: Model, params: Mapping[str, float], orbit_z, hops: int = POSE_HOPS, tol: float = POSE_TOL,
               period: int = 1) -> dict:
    """Does a run from the model's start pose (its ``start_point``: the robot dropped from its
    quasi-static pose) at ``params`` reach the orbit through ``orbit_z`` within ``hops`` returns?
    A period-k orbit (``period`` = k) has k section points, simulated from ``orbit_z``; each
    return's deviation is then from the nearest of them (the run may enter the cycle at any phase).
    Reported, not required: the start pose may lie in another basin."""
    from stability import section_points

    z0 = model.start_point(params)
    p = model.vector(params)
    options = {"t_max_per_return": model.max_period, "events_per_return": model.solve.max_events_per_return}
    try:
        cycle = (np.asarray(orbit_z, float).reshape(1, -1) if period == 1
                 else section_points(model.system, model.section, orbit_z, p, period, **options)[0])
        zs, traj = section_points(model.system, model.section, z0, p, hops, **options)
    except SimulationError as exc:
        return {"hops": hops, "reached": 0, "stopped": f"{type(exc).__name__}: {exc}", "reaches_orbit": False,
                "first_deviation": None, "last_deviation": None, "tol": tol}
    dev = (np.abs(np.asarray(zs)[:, None, :] - cycle[None, :, :]).max(axis=2).min(axis=1) if len(zs)
           else np.array([np.inf]))
    return {"hops": hops, "reached": len(zs), "stopped": traj.reason if len(zs) < hops else "",
            "first_deviation": float(dev[0]), "last_deviation": float(dev[-1]), "tol": tol,
            "reaches_orbit": bool(len(zs) == hops and dev[-1] <= tol)}


def _pose_line(v: dict) -> str:
    pc = v.get("from_start_pose")
    if not pc:
        return ""
    if not pc["reached"]:
        return f"from the start pose: {pc['stopped']}"
    return (f"{pc['reached']} of {pc['hops']} hops from the start pose: last deviation {pc['last_deviation']:.3g} "
            f"({'reaches the orbit' if pc['reaches_orbit'] else 'does NOT reach the orbit'}"
            + (f"; stopped: {pc['stopped']}" if pc["stopped"] else "") + ")")


SECOND_DERIVATIVE_DESCRIPTIONS = {
    "reduced": ("central differences (step {step:g} of each free parameter's scale) of exact orbits' values (Newton "
                "at each point, exact Jacobians); the orbit's dz/dp exact (implicit function theorem)"),
    "exact": "CasADi's exact second derivatives of the CVODES map",
    "fd": ("central differences (step {step:g} of each variable's scale) of the variational route's exact "
           "Jacobians; the fixed-point rows exact"),
}

SPECTRAL_DESCRIPTIONS = {
    "reduced": ("the spectral radius itself, 1 - rho / rho_max >= 0, of the exact Jacobian at Newton's orbit (not "
                "smooth where the largest moduli meet: see the spectral gap at the optimum)"),
    "jury": "Jury's conditions on J / rho_max (exactly rho <= rho_max, boundary included)",
    "stein": ("Stein's formulation: X = L L^T with s^2 X - (J/rho_max)^T X (J/rho_max) = m^2 I, tr X = nz, "
              "s <= 1, m >= eps (strictly rho < rho_max; conservative by at most rho_max eps^2 kappa^2 / 2, "
              "kappa the condition number of J's eigenvectors)"),
}


def _certificate(cert: dict) -> dict | None:
    """Stein's certificate for the result: numbers and lists (None for Jury's)."""
    if not cert:
        return None
    return {k: (np.asarray(v).tolist() if isinstance(v, np.ndarray) else v) for k, v in cert.items()}


def outcome(result: dict) -> tuple[bool, str]:
    """(success, one line): feasible and verified, or what binds / what failed."""
    if not result["feasible"]:
        return False, (f"infeasible: no orbit along {result['mode_sequence']} with spectral radius <= "
                       f"{result['max_spectral_radius']:g} within the bounds; binding: {', '.join(result['binding'])} "
                       f"(IPOPT: {result['status']}; its last point has rho = {result['spectral_radius_optimum']:.6g})"
                       + _near(result))
    v = result["verification"]
    if not v["verified"]:
        why = (v.get("reason") or ("the ordinary multipliers exceed rho_max" if not v["within_rho_max"] else
               f"the flow takes another mode sequence there: {v['sequence']}" if not v["sequence_held"] else
               f"the simulation from the start does not converge to the orbit "
               f"(last deviation {v['simulation']['last_deviation']:.3g})"))
        return False, f"the optimum does not verify: {why}"
    edge = [n for n in result["binding"] if n.startswith(SEQUENCE_CONSTRAINTS)]
    return True, (f"optimum: {_changes(result)}; rho {result['spectral_radius_start']:.6g} -> "
                  f"{result['spectral_radius_optimum']:.6g}"
                  + (f"; the held mode sequence would change past it ({', '.join(edge)} binds)" if edge else ""))


#: the constraints that keep the held mode sequence what the flow does (stability.optimize)
SEQUENCE_CONSTRAINTS = ("positive_duration", "transversal", "unfired")


def _near(result: dict) -> str:
    """The constraints near their limits at IPOPT's last point, and whether the held mode
    sequence is what stops it (one of its constraints violated or near its limit)."""
    near = [c for c in result["constraints"] if c.get("near")]
    text = "" if not near else ("; near their limits there (fractions of their start values): "
                                + ", ".join(f"{c['name']} at {c['value']:.3g}" for c in near))
    names = result["binding"] + [c["name"] for c in near]
    if any(n.startswith(SEQUENCE_CONSTRAINTS) for n in names):
        text += " - the held mode sequence would change there"
    return text


def _converged(sim: dict) -> str:
    if sim["converged"]:
        return "converged"
    return "NOT converged" if sim["convergence_expected"] else "not converged, as an orbit with rho >= 1 does not attract"


def _number(v) -> str:
    return "n/a" if v is None else f"{v:.3g}"


def _digits(v) -> str:
    return "n/a" if v is None else f"{v:.6g}"


def _changes(result: dict) -> str:
    return ", ".join(f"{f['name']} {f['start']:.8g} -> {f['optimum']:.8g} {f['unit']}" for f in result["free"])


def _switch_lines(result: dict) -> list[str]:
    """One line per sequence switch (--follow-sequences)."""
    out = []
    for k, sw in enumerate(result.get("sequence_switches", []), 1):
        at = ", ".join(f"{n} = {v:.10g}" for n, v in sw["at"].items())
        if sw["switched"]:
            held = "" if sw.get("objective_before") is None else (
                f"; the held side's objective there {sw['objective_before']:.10g} "
                f"({'feasible' if sw.get('feasible_before') else 'infeasible'})")
            out.append(f"sequence switch {k} at {at} ({sw['constraint']} binds): from [{sw['from']}] to [{sw['to']}]; "
                       f"rho {sw['spectral_radius_before']:.6g} on the held side at the edge, "
                       f"{sw['spectral_radius_after']:.6g} past it{held}")
        else:
            out.append(f"no sequence switch at {at} ({sw['constraint']} binds): {sw['reason']}")
    kept = result.get("kept_solve")
    if kept is not None and out and kept != len(result.get("solve_objectives", [])) - 1:
        out.append(f"kept the optimum of solve {kept + 1} (before switch {kept + 1}): objectives by solve "
                   + ", ".join(f"{x:.10g}" for x in result["solve_objectives"]) + "; the later sequences' were worse")
    return out


def format_optimize(result: dict) -> str:
    _ok, line = outcome(result)
    k = result.get("period_returns", 1)
    lines = [(f"{result['model']}: {result['objective']['name']} with spectral radius <= {result['max_spectral_radius']:g} "
             f"({result['spectral_constraint']['used']}{f', of P^{k}: a period-{k} orbit' if k > 1 else ''}) along "
             f"{result['mode_sequence']} (IPOPT: {result['status']})"),
             f"  {line}"]
    lines += [f"  {line}" for line in _switch_lines(result)]
    for f in result["free"]:
        rel = "" if f["relative_change"] is None else f" ({100 * f['relative_change']:+.4g} %)"
        lines.append(f"  {f['name']:<14} {f['start']:.10g} -> {f['optimum']:.10g} {f['unit']}{rel}"
                     + (f"  [at its {f['bound_active']} bound]" if f["bound_active"] else ""))
    for name in result["section_start"]:
        lines.append(f"  {name:<14} {result['section_start'][name]:.10g} -> {result['section_optimum'][name]:.10g} (section)")
    lines.append(f"  spectral radius {result['spectral_radius_start']:.8g} -> {result['spectral_radius_optimum']:.8g}; "
                 f"fixed-point residual {result['fixed_point_residual']:.3g}; binding: {', '.join(result['binding']) or 'none'}")
    v = result["verification"]
    if v is not None and v.get("newton_ok"):
        s = v["simulation"]
        lines.append(f"  check: Newton ({v['route']}) rho {v['spectral_radius']:.8g} (vs NLP {v['spectral_radius_vs_nlp_abs']:.2g}), "
                     f"Jacobian vs FD {v['checks']['jacobian_fd_max_rel_err']:.2g}, {s['reached']} returns from the start: "
                     f"last deviation {s['last_deviation']:.3g} ({_converged(s)}), "
                     f"rate {s['fitted_rate_per_return']:.6g}")
        if _pose_line(v):
            lines.append(f"  check: {_pose_line(v)}")
    for c in result.get("numeric_constraints", []):
        lines.append(f"  {c['name']}: {c['start']:.6g} -> {c['optimum']:.6g} ({c['description']})")
    c = result["cost"]
    lines.append(f"  cost: {c['iterations']} iterations, {c['wall_s']:.3g} s = {c['map_evaluation_equivalents']:.0f} map "
                 f"evaluations; constraint gradient vs FD {_number(result['constraint_gradient_check']['max_rel_err'])}")
    return "\n".join(lines)


def _cell(text: str) -> str:
    """A markdown table cell: its pipes escaped (|F_t| in a constraint's name)."""
    return str(text).replace("|", "\\|")


def report_markdown(result: dict, command: str | None = None) -> str:
    ok, line = outcome(result)
    md = [f"# tripedal optimize: {result['model']}", ""]
    if command:
        md += ["```", command, "```", ""]
    md += [f"**{'Verified optimum' if ok else 'No verified optimum'}**: {line}.", "",
           (f"Objective `{result['objective']['name']}`: {result['objective']['description']}; "
           f"{result['objective']['start']:.6g} at the start, {result['objective']['optimum']:.6g} at the optimum."),
           (f"Constraint: spectral radius of the exact Poincaré-map Jacobian <= {result['max_spectral_radius']:g} "
           f"(`--spectral-constraint {result['spectral_constraint']['requested']}`: "
           f"{result['spectral_constraint']['description']}), the orbit a fixed point, the mode sequence "
           f"{result['mode_sequence']} held"
           + (f", its edges (segment durations, event transversality, unfired guards) kept at "
              f"{result['edge_margin']:g} of their start values (--edge-margin)" if result.get("edge_margin") else "")
           + "."), "",
           *([f"A period-{result['period_returns']} orbit (`--period {result['period_returns']}`): a fixed point of "
              f"P^{result['period_returns']}, its {result['period_returns']} returns to the section one period; the "
              f"spectral radius is P^{result['period_returns']}'s, the gait's numbers are over the whole period. "
              f"`tripedal fixed-point --gait DIR/gait.toml --returns {result['period_returns']}` finds it again.", ""]
             if result.get("period_returns", 1) > 1 else []),
           *[f"- {line}" for line in _switch_lines(result)], "",
           "| | start | optimum | change |", "|---|---|---|---|"]
    for f in result["free"]:
        rel = "" if f["relative_change"] is None else f" ({100 * f['relative_change']:+.4g} %)"
        md.append(f"| {f['name']} ({f['unit']}) | {f['start']:.10g} | {f['optimum']:.10g} | {f['change']:+.6g}{rel} |")
    for name in result["section_start"]:
        a, b = result["section_start"][name], result["section_optimum"][name]
        md.append(f"| section {name} | {a:.10g} | {b:.10g} | {b - a:+.6g} |")
    md.append(f"| spectral radius | {result['spectral_radius_start']:.8g} | {result['spectral_radius_optimum']:.8g} | |")
    md += ["", (f"Fixed-point residual at the optimum (NLP): {result['fixed_point_residual']:.3g}. "
               f"Binding: {', '.join(result['binding']) or 'none'}."), "", "## Constraints at the optimum", "",
           "| constraint | kind | value | multiplier | active | near | violated |", "|---|---|---|---|---|---|---|"]
    for c in result["constraints"]:
        md.append(f"| {_cell(c['name'])} | {c['kind']} | {c['value']:.3g} | {c['multiplier']:.3g} | {c['active']} | "
                  f"{c['near']} | {c['violated']} |")
    if result.get("gait_numbers"):
        g0, g1 = result["gait_numbers"]["start"], result["gait_numbers"]["optimum"]
        md += ["", "## The gait at the start and at the optimum (one sampled period each)", "",
               "| | start | optimum |", "|---|---|---|"]
        for key, label in GAIT_NUMBERS.items():
            md.append(f"| {label} | {_digits(g0.get(key))} | {_digits(g1.get(key))} |")
        for side, g in (("start", g0), ("optimum", g1)):
            if "error" in g:
                md.append(f"\nAt the {side}: {g['error']}")
    if result.get("numeric_constraints"):
        md += ["", "## Contact, hardware and speed constraints (the robot's; feasible >= 0, an equality = 0)", "",
               (f"Friction margin {result['friction_margin']:g}; sliding toes "
                f"{'allowed' if result['allow_slip'] else 'not allowed (a sequence with a sliding toe is refused)'}."),
               "", "| constraint | kind | start | optimum | scaled value |", "|---|---|---|---|---|"]
        for c in result["numeric_constraints"]:
            md.append(f"| {_cell(c['name'])} | {c['kind']} | {c['start']:.6g} | {c['optimum']:.6g} | "
                      f"{_cell(c['description'])} |")
    if result.get("constraints_not_applied"):
        md += ["", "Not applied on this model: " + "; ".join(f"`{c['name']}`: {c['reason']}"
                                                        for c in result["constraints_not_applied"]) + "."]
    cert = result["spectral_constraint"]["stein_certificate"]
    if cert is not None:
        md += ["", (f"Stein's certificate at the optimum: certified radius {cert['certified_radius']:.10g}, m = "
                    f"{cert['m']:.3g} (eps {cert['eps']:g}), residuals max {cert['stein_residual_max_abs']:.2g}, X's "
                    f"smallest eigenvalue {cert['X_min_eigenvalue']:.3g} (condition number "
                    f"{cert['X_condition_number']:.3g}); rho_max - rho = {cert['margin_rho_max_minus_rho']:.3g}; "
                    f"nearest the circle: {cert['nearest_the_circle']}.")]
    v = result["verification"]
    md += ["", "## Checks", ""]
    g = result["constraint_gradient_check"]
    how = result.get("second_derivatives", {}).get("description", SECOND_DERIVATIVE_DESCRIPTIONS["exact"])
    if result.get("nlp", {}).get("used") == "reduced":
        md.append(f"- Reduced gradients ({how}) vs central differences at 10x the step: max rel. error "
                  f"{_number(g['max_rel_err'])}; the orbit's dz/dp (implicit function theorem) vs differences of "
                  f"Newton's orbits: {_number(g.get('dz_dq_max_rel_err'))}" + (f" ({g['error']})" if g.get("error") else "")
                  + f". Spectral gap at the optimum (largest modulus minus the next): "
                  f"{_number(result['spectral_constraint']['spectral_gap'])}.")
    else:
        md.append(f"- Gradient of the spectral-radius constraint ({how}) "
                  f"vs central differences (step {_number(g['step'])}, scaled variables) of the {g['route']} route's exact "
                  f"Jacobians: max rel. error {_number(g['max_rel_err'])}" + (f" ({g['error']})" if g.get("error") else "") + ".")
    if v is None:
        md.append("- The optimum is infeasible: no verification.")
    elif not v.get("newton_ok"):
        md.append(f"- Newton at the optimum's parameters failed: {v['reason']}")
    else:
        s = v["simulation"]
        ch = v["checks"]
        md += [(f"- Newton along the model's route ({v['route']}) from the optimum: |z - z_NLP| = {v['z_vs_nlp_max_abs']:.3g}, "
               f"residual {v['residual']:.3g}, mode sequence {v['sequence']} ({'held' if v['sequence_held'] else 'CHANGED'})."),
               (f"- Ordinary multipliers (eigenvalues of that Jacobian): spectral radius {v['spectral_radius']:.10g}, "
               f"rho - rho_max = {v['spectral_radius'] - result['max_spectral_radius']:+.2g} "
               f"({'within' if v['within_rho_max'] else 'NOT within'} the accepted {RHO_SLACK:g} relative, IPOPT's "
               f"constraint tolerance); vs the NLP's {v['spectral_radius_vs_nlp_abs']:.3g}."),
               (f"- Jacobian vs central differences {ch['jacobian_fd_max_rel_err']:.3g}, vs the saltation product "
               f"{ch['jacobian_saltation_max_rel_err']:.3g}; map vs simulation {ch['map_vs_simulation_max_abs_err']:.3g}."),
               (f"- {s['returns']} returns simulated from the start's section point {np.round(s['from'], 10).tolist()} at "
               f"the optimum's parameters: deviation {s['first_deviation']:.3g} after the first, {s['last_deviation']:.3g} "
               f"after the last ({_converged(s)}; tolerance {s['converge_tol']:g}); "
               f"fitted rate per return {s['fitted_rate_per_return']:.6g}.")]
        if _pose_line(v):
            md.append(f"- {_pose_line(v)[0].upper()}{_pose_line(v)[1:]} (the model's start pose at the optimum's "
                      f"parameters, tolerance {v['from_start_pose']['tol']:g}; reported, not required: the pose may "
                      f"lie in another basin).")
    c = result["cost"]
    md += ["", "## Cost", "", (f"{c['iterations']} IPOPT iterations, {c['wall_s']:.3g} s wall = "
           f"{c['map_evaluation_equivalents']:.0f} map-evaluation equivalents (one map value: {1e3 * c['map_seconds']:.3g} ms); "
           f"evaluations: {', '.join(f'{k} {v}' for k, v in c['evaluations'].items())}."), "",
           "## Iterations", "", "| iteration | objective | residual | spectral radius | free parameters |",
           "|---|---|---|---|---|"]
    for it in result["iterations"]:
        md.append(f"| {it['iteration']} | {it['objective']:.6e} | {it['fixed_point_residual']:.2e} | "
                  f"{it['spectral_radius']:.8f} | {', '.join(f'{k} = {v:.8g}' for k, v in it['free'].items())} |")
    md += ["", "## Not covered yet", ""] + [f"- {n}" for n in result["not_covered"]]
    return "\n".join(md) + "\n"


def run_optimize(model: Model, params: Mapping[str, float], out_dir, *, command: str | None = None,
                 **options) -> tuple[dict, list[Path]]:
    """The study, written to ``out_dir/result.json`` and ``out_dir/report.md``."""
    result = optimize_study(model, params, **options)
    out = Path(out_dir)
    files = [write_json(out / "result.json", {**result, "command": command}),
             write_text(out / "report.md", report_markdown(result, command))]
    if model.gait_file is not None:   # the optimum as a gait file: --gait DIR/gait.toml rebuilds it
        ok, line = outcome(result)
        k = result["period_returns"]
        period = f"a period-{k} orbit (fixed-point --returns {k}). " if k > 1 else ""
        files.append(write_text(out / "gait.toml", model.gait_file(
            result["parameters_optimum"], f"tripedal optimize ({'verified' if ok else 'NOT verified'}): {command or ''}",
            f"{period}{'Optimum' if ok else 'Last point (no verified optimum)'} of tripedal optimize: {line}"[:300])))
    return result, files
