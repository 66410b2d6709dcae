"""The planar spring-loaded inverted pendulum (SLIP) with a fixed touchdown angle.

Point mass ``mass`` on a massless linear spring leg (stiffness ``k``, rest
length ``leg_length`` = L0), running on level ground.  The leg is placed at
the fixed angle alpha0 = ``touchdown_angle`` (degrees, measured from the
horizontal, foot ahead of the mass) - the fixed-angle stepping policy of
Ghigliazza, Altendorfer, Holmes & Koditschek (2003); the benchmark numbers
are those of Seyfarth, Geyer, Guenther & Blickhan (2002), J. Biomech. 35:649
(mass 80 kg, k 20 kN/m, L0 1 m, E/m = 22.31 J/kg: 5 m/s at a 1 m apex).

State x = (x, y, vx, vy, x_foot): mass position (m) and velocity (m/s), and
the foot position on the ground (m), meaningful in stance only.

* flight: ballistic, closed-form flow.  Guards: ``touchdown`` when
  y - L0 sin(alpha0) falls through zero (reset places the foot,
  x_foot = x + L0 cos alpha0), ``apex`` when vy falls through zero (the
  Poincaré section), and the failure ``ground`` (y = 0 with no touchdown:
  an apex below the touchdown height);
* stance: spring force k (L0 - r) along the leg, r = |(x - x_foot, y)|,
  plus gravity.  Guards: ``liftoff`` at r = L0 rising, with the condition
  that vx >= 0 (a liftoff with backward velocity is rejected: the gait has
  reversed, which the forward-running apex map does not describe), and the
  failure ``ground`` when the mass reaches y = 0.

The system is conservative: E/m = g y + |v|^2/2 (+ spring energy in stance)
is the parameter ``energy``.  The apex section then has one coordinate, the
apex height y; the forward speed at apex is vx = sqrt(2 (energy - g y)).
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from stability.system import HybridSystem, Section, Variable

from ..model import TEMPLATE_SOLVE_POLICY, Model, Parameter
from .point_mass import flight_mode, leg_length, leg_vector, stance_mode

PARAMETERS = (
    Parameter("mass", "kg", 80.0, "body mass m (Seyfarth et al. 2002)", positive=True),
    Parameter("k", "N/m", 20000.0, "leg spring stiffness (Seyfarth et al. 2002)", positive=True),
    Parameter("leg_length", "m", 1.0, "leg rest length L0 (Seyfarth et al. 2002)", positive=True),
    Parameter("gravity", "m/s^2", 9.81, "gravitational acceleration g", positive=True),
    Parameter("touchdown_angle", "deg", 68.0,
              "touchdown leg angle alpha0, degrees from the horizontal (foot ahead of the mass)",
              positive=True, maximum=90.0),
    Parameter("energy", "J/kg", 22.31,
              "mass-specific energy E/m = g y + |v|^2/2 at apex (22.31 = 5 m/s at a 1 m apex)", positive=True),
)

STATES = (
    Variable("x", "m", "horizontal position of the mass"),
    Variable("y", "m", "height of the mass above the ground"),
    Variable("vx", "m/s", "horizontal velocity"),
    Variable("vy", "m/s", "vertical velocity"),
    Variable("x_foot", "m", "foot position on the ground (set at touchdown; unused in flight)"),
)

#: Index of each parameter in the system's parameter vector.
MASS, K, L0, G, ALPHA, ENERGY = range(6)

_DEG = math.pi / 180.0


def alpha_rad(p):
    """Touchdown angle in radians (the parameter is in degrees)."""
    return p[ALPHA] * _DEG


def touchdown_height(p):
    return p[L0] * ca.sin(alpha_rad(p))


def spring_force(x, p):
    """Axial spring force k (L0 - r) on the mass (N, positive = pushing)."""
    return p[K] * (p[L0] - leg_length(x))


def stance_field(x, p):
    dx, dy = leg_vector(x)
    r = leg_length(x)
    a = spring_force(x, p) / (p[MASS] * r)
    return ca.vertcat(x[2], x[3], a * dx, a * dy - p[G], 0.0)


def place_foot(x, p):
    """Touchdown reset: the foot lands L0 cos(alpha0) ahead of the mass."""
    return ca.vertcat(x[0], x[1], x[2], x[3], x[0] + p[L0] * ca.cos(alpha_rad(p)))


def specific_energy(x, p):
    """E/m = g y + |v|^2/2 + (k/m)(L0 - r)^2/2 in stance (J/kg)."""
    r = leg_length(x)
    return p[G] * x[1] + 0.5 * (x[2]**2 + x[3]**2) + 0.5 * p[K] / p[MASS] * (p[L0] - r)**2


def flight_energy(x, p):
    """E/m = g y + |v|^2/2 (J/kg), the energy of a flight state."""
    return p[G] * x[1] + 0.5 * (x[2]**2 + x[3]**2)


#: Event condition of the liftoff guard: vx >= 0, i.e. reject liftoff with backward velocity.
#: (A CasADi identifier: the engine names a CasADi Function after it.)
BACKWARD_LIFTOFF = "forward_liftoff_velocity"


def build_system() -> HybridSystem:
    flight = flight_mode(G, touchdown_height, place_foot, "apex below the touchdown height L0 sin alpha0")
    stance = stance_mode(stance_field, L0, ((BACKWARD_LIFTOFF, lambda x, p: x[2]),))
    return HybridSystem(
        "slip",
        states=STATES,
        parameters=tuple(Variable(p.name, p.unit, p.description) for p in PARAMETERS),
        modes={"flight": flight, "stance": stance},
    )


def _apex_speed(y, p):
    return ca.sqrt(2.0 * (p[ENERGY] - p[G] * y))


SECTION = Section(
    mode="flight",
    guard="apex",
    coordinates=(Variable("y", "m", "apex height"),),
    lift=lambda z, p: ca.vertcat(0.0, z[0], _apex_speed(z[0], p), 0.0, 0.0),
    project=lambda x, p: x[1],
    removed=(
        "flow direction: the apex section vy = 0",
        "cyclic horizontal position x (set to 0 on the section)",
        "foot position x_foot (irrelevant in flight, set by the touchdown reset)",
        "energy E/m: conserved, fixed by the parameter 'energy' (vx = sqrt(2 (energy - g y)))",
    ),
)


def search_range(params) -> list[tuple[float, float]]:
    """Apex heights with a touchdown and a positive forward speed: (L0 sin alpha0, E/g), shrunk by 1e-6 m."""
    lo = params["leg_length"] * math.sin(math.radians(params["touchdown_angle"])) + 1e-6
    hi = params["energy"] / params["gravity"] - 1e-6
    return [(lo, hi)]


def initial_guess(params) -> np.ndarray:
    """1.0 m (the benchmark's apex height), moved inside the admissible apex range if needed."""
    (lo, hi), = search_range(params)
    if hi <= lo:
        return np.array([1.0])
    return np.array([min(max(1.0, lo + 0.05 * (hi - lo)), hi - 0.05 * (hi - lo))])


_xs, _ps = ca.SX.sym("x", 5), ca.SX.sym("p", len(PARAMETERS))
_ENERGY = ca.Function("slip_energy", [_xs, _ps], [specific_energy(_xs, _ps)])
_LEG = ca.Function("slip_leg_length", [_xs], [leg_length(_xs)])


def diagnostics(trajectory, params) -> dict:
    """Physical checks of one period: energy drift at liftoff, liftoff state, compression, speed."""
    p = np.array([params[n] for n in trajectory.system.parameter_names])
    energy = params["energy"]
    drift = np.nan
    liftoff = None
    for e in trajectory.events:
        if e.mode == "stance" and e.guard == "liftoff":
            liftoff = e
            drift = (float(_ENERGY(e.state_before, p)) - energy) / energy
    stance_states = [seg.x for seg in trajectory.segments if seg.mode == "stance"]
    out: dict = {"energy_drift_at_liftoff_rel": drift}
    if stance_states:
        xs = np.concatenate(stance_states)
        r = np.array([float(_LEG(x)) for x in xs])
        out["max_leg_compression"] = float(params["leg_length"] - r.min())
        out["peak_leg_force"] = float(params["k"] * (params["leg_length"] - r.min()))
        out["min_mass_height"] = float(xs[:, 1].min())
        out["max_energy_drift_in_stance_rel"] = float(
            max(abs(float(_ENERGY(x, p)) - energy) for x in xs) / energy)
    if liftoff is not None:
        xl = liftoff.state_before
        out["liftoff_speed"] = float(math.hypot(xl[2], xl[3]))
        out["liftoff_vx"] = float(xl[2])
        out["liftoff_vy"] = float(xl[3])
        out["liftoff_angle_deg"] = float(math.degrees(math.atan2(xl[1], xl[0] - xl[4])))
    touchdowns = [e for e in trajectory.events if e.guard == "touchdown"]
    lifts = [e for e in trajectory.events if e.guard == "liftoff"]
    if touchdowns and lifts:
        out["stance_time"] = float(lifts[0].time - touchdowns[0].time)
    if trajectory.events:
        last = trajectory.events[-1]
        period = last.time
        out["stride_length"] = float(last.state_after[0] - trajectory.segments[0].x[0, 0])
        out["mean_forward_speed"] = float(out["stride_length"] / period) if period > 0 else np.nan
    return out


# -- the self-stable window (Seyfarth et al. 2002, Fig. 3) ---------------------------------

def _resolved(params, touchdown_angle=None):
    m = model()
    values = m.resolve(params)
    if touchdown_angle is not None:
        values["touchdown_angle"] = float(touchdown_angle)
    return m, values


def min_return_gap(params=None, touchdown_angle=None, samples: int = 16) -> tuple[float, float]:
    """(y, min of P(y) - y) between the two fixed points' region, by simulation.

    P(y) - y is positive just above touchdown height, dips to a local
    minimum, and rises again; the two fixed points exist where that minimum
    is <= 0, so the fold is where it crosses zero.  The minimum is bracketed
    on a coarse scan of the admissible apex heights (points where the
    simulation fails are skipped) and refined with a bounded Brent search.
    """
    from scipy.optimize import minimize_scalar

    from stability import SimulationError, simulated_map

    m, values = _resolved(params, touchdown_angle)
    p = m.vector(values)
    (lo, hi), = search_range(values)

    def gap(y):
        return float(simulated_map(m.system, m.section, [y], p, t_max=m.max_period)[0][0] - y)

    ys = np.linspace(lo, hi, samples)
    F = np.full(samples, np.nan)
    for i, y in enumerate(ys):
        try:
            F[i] = gap(y)
        except SimulationError:
            pass
    # the first interior local minimum of the valid part of the scan
    valid = np.flatnonzero(np.isfinite(F))
    if valid.size < 3:
        raise ValueError(f"slip: the apex map is defined at too few apex heights at {values}")
    run = valid[: np.argmax(np.diff(np.append(valid, -2)) != 1) + 1]   # first contiguous run
    i_min = run[np.argmin(F[run])]
    if i_min in (run[0], run[-1]):
        raise ValueError(f"slip: no interior minimum of P(y) - y on the scan at touchdown_angle = "
                         f"{values['touchdown_angle']} deg")
    res = minimize_scalar(gap, bounds=(ys[i_min - 1], ys[i_min + 1]), method="bounded",
                          options={"xatol": 1e-9})
    return float(res.x), float(res.fun)


def fold_angle(params=None, bracket=(66.0, 67.0), xtol: float = 1e-8) -> float:
    """Touchdown angle (deg) of the fold: below it the period-1 fixed points cease to exist.

    Root in ``bracket`` of alpha -> min_y (P(y) - y) (see :func:`min_return_gap`).
    """
    from scipy.optimize import brentq

    def h(alpha):
        return min_return_gap(params, alpha)[1]

    a, b = map(float, bracket)
    ha, hb = h(a), h(b)
    if not ha * hb < 0:
        raise ValueError(f"slip: touchdown_angle bracket {bracket} does not straddle the fold "
                         f"(min of P(y) - y: {ha:.3g} at {a}, {hb:.3g} at {b})")
    return float(brentq(h, a, b, xtol=xtol))


def flip_angle(params=None, bracket=(68.0, 69.0), xtol: float = 1e-8, y_guess: float = 0.94) -> float:
    """Touchdown angle (deg) where the lower (self-stable) fixed point's multiplier reaches -1.

    Root in ``bracket`` of alpha -> lambda(alpha) + 1, the fixed point tracked by
    Newton (exact CasADi Jacobian) from the previous one.
    """
    from scipy.optimize import brentq

    from stability import fixed_point

    last = [np.array([y_guess])]

    def h(alpha):
        m, values = _resolved(params, alpha)
        fp = fixed_point(m.system, m.section, m.vector(values), last[0], t_max=m.max_period, check=False)
        last[0] = fp.z
        return float(fp.multipliers[0].value.real) + 1.0

    a, b = map(float, bracket)
    ha, hb = h(a), h(b)
    if not ha * hb < 0:
        raise ValueError(f"slip: touchdown_angle bracket {bracket} does not straddle the period doubling "
                         f"(lambda + 1: {ha:.3g} at {a}, {hb:.3g} at {b})")
    return float(brentq(h, a, b, xtol=xtol))


def self_stable_window(params=None, fold_bracket=(66.0, 67.0), flip_bracket=(68.0, 69.0),
                       xtol: float = 1e-8) -> tuple[float, float]:
    """(fold, flip) touchdown angles (deg) bounding the self-stable window at ``params``."""
    return fold_angle(params, fold_bracket, xtol), flip_angle(params, flip_bracket, xtol)


def model() -> Model:
    return Model(
        name="slip",
        system=build_system(),
        section=SECTION,
        parameters=PARAMETERS,
        initial_guess=initial_guess,
        apex_height=lambda z, params: float(z[0]),
        diagnostics=diagnostics,
        search_range=search_range,
        notes=("touchdown_angle in degrees from the horizontal (Seyfarth et al. 2002 convention)",
               "energy is the mass-specific energy E/m (J/kg), conserved: a 1-D apex-height map"),
        solve=TEMPLATE_SOLVE_POLICY,
    )
