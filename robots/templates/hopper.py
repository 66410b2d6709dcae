"""The actively damped (AD) vertical hopper template (paper Sec. II-A).

State x = (chi, chi_dot): chi = z - rho is the spring deflection (m), zero at
touchdown and liftoff, and z the height of the mass above the ground.

* flight, eq. ``flight``:  chi'' = -gamma (closed form, no integrator);
* stance, eq. ``stance``:  chi'' + (c/mu) chi' + (k/mu) chi = tau  [- gamma],
  with the AD law of eq. ``controller``, tau = k_t cos(angle x), in the
  coordinates of eq. ``first_order_dyn``: x1 = chi, x2 = chi'/omega,
  omega = sqrt(k/mu).

Angle convention (the one that makes the law *inject* energy): angle x is
the four-quadrant angle of (x1, x2) measured from the x2 axis,
angle x = atan2(x1, x2), so cos(angle x) = x2/|x|.  Then tau chi' =
k_t omega x2^2/|x| >= 0 over all of stance.  (The principal branch
arctan(x1/x2) would give cos >= 0 always: it brakes the compression as much
as it drives the decompression and injects almost nothing.)

Gravity in stance: the paper's eq. ``stance`` has none; a physical hopper
has it.  ``stance_gravity = 1`` (default) adds -gamma in stance;
``stance_gravity = 0`` is the paper's literal form.

Stance is bilateral as in the paper: it ends when x1 = 0 with x2 > 0,
whatever the sign of the leg force; the diagnostics report the minimum leg
force (negative = the ground would have to pull) and flag orbits on which
the body would reach the ground (chi <= -rho).
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from stability.system import FALLING, RISING, Guard, HybridSystem, Mode, Section, Variable

from ..model import TEMPLATE_SOLVE_POLICY, Model, Parameter

PARAMETERS = (
    Parameter("kt", "m/s^2", None, "AD gain k_t (mass-normalised), eq. controller", nonnegative=True),
    Parameter("c", "N s/m", 3.2, "damping constant c, Table 'Model Parameters'", nonnegative=True),
    Parameter("k", "N/m", 1500.0, "spring constant k, Table 'Model Parameters'", positive=True),
    Parameter("mass", "kg", 6.173, "mass mu, Table 'Model Parameters'", positive=True),
    Parameter("rest_length", "m", 0.18, "spring rest length rho, Table 'Model Parameters'", positive=True),
    Parameter("gravity", "m/s^2", 9.81, "gravitational acceleration gamma", positive=True),
    Parameter("stance_gravity", "", 1.0, "true: gravity acts in stance (physical); false: the paper's literal eq. stance",
              boolean=True),
)
#: The paper's starting height of the mass, chi0 in Table "Model Parameters" (m).
START_HEIGHT = 0.28
#: N; a leg force below -PULL_TOLERANCE counts as the ground pulling (the literal form's orbits
#: touch down at exactly zero force, which integration puts at ~ -1e-9 N).
PULL_TOLERANCE = 1e-6


def _unpack(p):
    return p[0], p[1], p[2], p[3], p[4], p[5], p[6]  # kt, c, k, mass, rho, gamma, stance_gravity


def stance_acceleration(x, p):
    """chi'' in stance: eqs. ``stance`` + ``controller`` (+ gravity if stance_gravity)."""
    kt, c, k, mass, _rho, gamma, sg = _unpack(p)
    chi, chi_dot = x[0], x[1]
    omega = ca.sqrt(k / mass)
    x1, x2 = chi, chi_dot / omega
    tau = kt * x2 / ca.sqrt(x1**2 + x2**2)   # k_t cos(angle x), four-quadrant angle from the x2 axis
    return -(c / mass) * chi_dot - (k / mass) * chi + tau - sg * gamma


def leg_force(x, p):
    """Force of the leg on the mass in stance (N): spring, damper and AD input."""
    kt, c, k, mass, _rho, gamma, sg = _unpack(p)
    omega = ca.sqrt(k / mass)
    x1, x2 = x[0], x[1] / omega
    return -c * x[1] - k * x[0] + mass * kt * x2 / ca.sqrt(x1**2 + x2**2)


def _flight_flow(x0, t, p):
    gamma = p[5]
    return ca.vertcat(x0[0] + x0[1] * t - 0.5 * gamma * t**2, x0[1] - gamma * t)


def build_system() -> HybridSystem:
    flight = Mode(
        "flight",
        lambda x, p: ca.vertcat(x[1], -p[5]),
        (
            Guard("touchdown", lambda x, p: x[0], FALLING, next_mode="stance"),
            Guard("apex", lambda x, p: x[1], FALLING, next_mode="flight"),
        ),
        flow=_flight_flow,
    )
    stance = Mode(
        "stance",
        lambda x, p: ca.vertcat(x[1], stance_acceleration(x, p)),
        (Guard("liftoff", lambda x, p: x[0], RISING, next_mode="flight"),),
    )
    return HybridSystem(
        "hopper",
        states=(Variable("chi", "m", "spring deflection = mass height - rest length"),
                Variable("chi_dot", "m/s", "deflection rate")),
        parameters=tuple(Variable(p.name, p.unit, p.description) for p in PARAMETERS),
        modes={"flight": flight, "stance": stance},
    )


SECTION = Section(
    mode="flight",
    guard="apex",
    coordinates=(Variable("chi", "m", "deflection coordinate at apex (apex height - rest length)"),),
    lift=lambda z, p: ca.vertcat(z[0], 0.0),
    project=lambda x, p: x[0],
    removed=("flow direction: the apex section chi_dot = 0",),
)


def diagnostics(trajectory, params) -> dict:
    """Physical flags of one period: minimum leg force and lowest mass height."""
    p = np.array([params[n] for n in trajectory.system.parameter_names])
    fmin, chi_min = np.inf, np.inf
    for seg in trajectory.segments:
        if seg.mode == "stance":
            forces = [float(_LEG_FORCE(x, p)) for x in seg.x]
            fmin = min(fmin, min(forces))
        chi_min = min(chi_min, float(seg.x[:, 0].min()))
    rho = params["rest_length"]
    return {
        "min_leg_force": fmin,
        "ground_must_pull": bool(fmin < -PULL_TOLERANCE),
        "min_mass_height": chi_min + rho,
        "unphysical": bool(chi_min <= -rho),
        "max_compression": -chi_min,
    }


_xs, _ps = ca.SX.sym("x", 2), ca.SX.sym("p", len(PARAMETERS))
_LEG_FORCE = ca.Function("leg_force", [_xs, _ps], [leg_force(_xs, _ps)])


def literal_form_apex(params) -> float:
    """chi* of the paper's literal form (no stance gravity), in closed form (m).

    On that orbit the AD input exactly cancels the damping in stance: with
    x2 = chi'/omega, tau = kt x2/|x| and |x| = r constant, the damping term
    -2 beta omega x2 and tau/omega cancel when r = mu kt / (c omega), so the
    liftoff speed is omega r = mu kt / c and chi* = (mu kt / c)^2 / (2 gamma).
    Exact for stance_gravity = 0; a good Newton guess with gravity.
    """
    if params["c"] <= 0 or params["kt"] <= 0:
        return float("nan")
    return (params["mass"] * params["kt"] / params["c"]) ** 2 / (2 * params["gravity"])


def _initial_guess(params) -> np.ndarray:
    guess = literal_form_apex(params)
    return np.array([guess if np.isfinite(guess) and guess > 0 else START_HEIGHT - params["rest_length"]])


def _search_range(params) -> list[tuple[float, float]]:
    """Apex deflections to scan for ``--all``: up to twice the literal form's closed-form chi*."""
    guess = literal_form_apex(params)
    return [(1e-3, max(2.0, 2.0 * guess if np.isfinite(guess) else 0.5 * params["kt"] ** 2 + 1.0))]


def leg_deflection(X, params):
    """Stance states (chi, chi') -> the AD plane's (x1, rate): chi is already the deflection."""
    return X[:, 0], X[:, 1]


def model() -> Model:
    return Model(
        name="hopper",
        system=build_system(),
        section=SECTION,
        parameters=PARAMETERS,
        initial_guess=_initial_guess,
        start=lambda params: np.array([START_HEIGHT - params["rest_length"]]),
        apex_height=lambda z, params: float(z[0] + params["rest_length"]),
        diagnostics=diagnostics,
        search_range=_search_range,
        leg_deflection=leg_deflection,
        notes=("AD law: tau = k_t x2/|x| (four-quadrant angle from the x2 axis); injects energy over stance",),
        solve=TEMPLATE_SOLVE_POLICY,
    )
