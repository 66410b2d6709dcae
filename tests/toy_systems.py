"""Small hybrid systems with closed-form answers, for testing the engine."""
import casadi as ca

from stability import FALLING, RISING, Guard, HybridSystem, Mode, Section, Variable


def kicked_ball() -> tuple[HybridSystem, Section]:
    """A ball bouncing with restitution e and a velocity kick b at each impact.

    State (h, v); parameters (g, e, b).  Impact: v+ = -e v- + b.  Apex map:
    h' = (e sqrt(2 g h) + b)^2 / (2 g); fixed point sqrt(2 g h*) = b/(1 - e),
    and its multiplier is exactly e (e = 0: a plastic impact, multiplier 0).
    """
    def flow(x, t, p):
        return ca.vertcat(x[0] + x[1] * t - 0.5 * p[0] * t**2, x[1] - p[0] * t)

    air = Mode("air", lambda x, p: ca.vertcat(x[1], -p[0]), (
        Guard("impact", lambda x, p: x[0], FALLING, next_mode="air",
              reset=lambda x, p: ca.vertcat(x[0], -p[1] * x[1] + p[2])),
        Guard("apex", lambda x, p: x[1], FALLING, next_mode="air"),
    ), flow=flow)
    system = HybridSystem("kicked_ball", (Variable("h", "m"), Variable("v", "m/s")),
                          (Variable("g", "m/s^2"), Variable("e"), Variable("b", "m/s")), {"air": air})
    section = Section("air", "apex", (Variable("h", "m"),), lambda z, p: ca.vertcat(z[0], 0.0),
                      lambda x, p: x[0], removed=("flow direction (apex)",))
    return system, section


def line(speed: float = 1.0, guards=()) -> HybridSystem:
    """x' = speed in one mode 'run', with the given guards (for direction tests)."""
    return HybridSystem("line", (Variable("x"),), (Variable("dummy"),),
                        {"run": Mode("run", lambda x, p: ca.vertcat(speed + 0 * p[0]), tuple(guards)),
                         "done": Mode("done", lambda x, p: ca.vertcat(0 * x[0]), ())})


def kicked_ball_with_sensor() -> tuple[HybridSystem, Section]:
    """The kicked ball plus a level H it may rise through: an extra event above H.

    Parameters (g, e, b, H, kappa): passing H upward scales the velocity by
    kappa, so orbits whose apex is above H take the sequence
    impact -> sensor -> apex, and the others impact -> apex.
    """
    def flow(x, t, p):
        return ca.vertcat(x[0] + x[1] * t - 0.5 * p[0] * t**2, x[1] - p[0] * t)

    air = Mode("air", lambda x, p: ca.vertcat(x[1], -p[0]), (
        Guard("impact", lambda x, p: x[0], FALLING, next_mode="air",
              reset=lambda x, p: ca.vertcat(x[0], -p[1] * x[1] + p[2])),
        Guard("sensor", lambda x, p: x[0] - p[3], RISING, next_mode="air",
              reset=lambda x, p: ca.vertcat(x[0], p[4] * x[1])),
        Guard("apex", lambda x, p: x[1], FALLING, next_mode="air"),
    ), flow=flow)
    system = HybridSystem("sensor_ball", (Variable("h", "m"), Variable("v", "m/s")),
                          (Variable("g"), Variable("e"), Variable("b"), Variable("H"), Variable("kappa")),
                          {"air": air})
    section = Section("air", "apex", (Variable("h", "m"),), lambda z, p: ca.vertcat(z[0], 0.0),
                      lambda x, p: x[0], removed=("flow direction (apex)",))
    return system, section


def ball_with_chosen_impact() -> tuple[HybridSystem, Section]:
    """The kicked ball whose impact law is chosen at the event (Guard.choose / Guard.branch).

    Parameters (g, e_hard, e_soft, b, v_c, v_gap): an impact faster than v_c + v_gap is "hard"
    (v+ = -e_hard v- + b), one slower than v_c - v_gap is "soft" (e_soft), and in between no law
    is defined (choose raises OutcomeUndefined). A fixed point with impact speed b/(1 - e) in a
    branch's range has multiplier exactly that branch's e.
    """
    import numpy as np

    from stability.system import OutcomeUndefined

    def flow(x, t, p):
        return ca.vertcat(x[0] + x[1] * t - 0.5 * p[0] * t**2, x[1] - p[0] * t)

    def impact_function(x, p):
        return x[0]

    def choose(x, p):
        speed = -float(x[1])
        if speed > p[4] + p[5]:
            return "impact hard"
        if speed < p[4] - p[5]:
            return "impact soft"
        raise OutcomeUndefined(f"impact speed {speed:.3f} m/s is within v_gap of v_c")

    def branch(name):
        e = {"impact hard": 1, "impact soft": 2}[name]
        return Guard(name, impact_function, FALLING, next_mode="air",
                     reset=lambda x, p: ca.vertcat(x[0], -p[e] * x[1] + p[3]))

    air = Mode("air", lambda x, p: ca.vertcat(x[1], -p[0]), (
        Guard("impact", impact_function, FALLING, choose=choose, branch=branch),
        Guard("apex", lambda x, p: x[1], FALLING, next_mode="air"),
    ), flow=flow)
    system = HybridSystem("chosen_ball", (Variable("h", "m"), Variable("v", "m/s")),
                          tuple(Variable(n) for n in ("g", "e_hard", "e_soft", "b", "v_c", "v_gap")),
                          {"air": air})
    section = Section("air", "apex", (Variable("h", "m"),), lambda z, p: ca.vertcat(z[0], 0.0),
                      lambda x, p: x[0], removed=("flow direction (apex)",))
    return system, section


def harvested_logistic() -> tuple[HybridSystem, Section]:
    """A population u growing logistically, u' = u (lam - u), censused and harvested once a year.

    State (u, s), s' = 1 the time since the last harvest; parameters (lam, kappa). The guard
    ``harvest`` (s = 1, rising) keeps the fraction kappa: u -> kappa u, s -> 0. The flow of one
    year is the logistic solution phi(u) = lam u e^lam / (lam + u (e^lam - 1)), so the census map
    is P(u) = kappa phi(u), in closed form:

    * the extinct branch u = 0 for every lam, multiplier kappa e^lam;
    * the surviving branch u*(lam) = lam (kappa e^lam - 1) / (e^lam - 1), multiplier
      1 / (kappa e^lam).

    They cross at lam* = -ln kappa (a transcritical bifurcation): there each branch's multiplier
    passes +1 while lam keeps increasing along it (no fold). The extinct branch loses stability
    there, the surviving one gains it.
    """
    def flow_field(x, p):
        return ca.vertcat(x[0] * (p[0] - x[0]), 1.0)

    year = Mode("year", flow_field, (
        Guard("harvest", lambda x, p: x[1] - 1.0, RISING, next_mode="year",
              reset=lambda x, p: ca.vertcat(p[1] * x[0], 0.0)),
    ))
    system = HybridSystem("harvested_logistic", (Variable("u"), Variable("s", "yr")),
                          (Variable("lam", "1/yr"), Variable("kappa")), {"year": year})
    section = Section("year", "harvest", (Variable("u"),), lambda z, p: ca.vertcat(z[0], 0.0),
                      lambda x, p: x[0], removed=("flow direction (the clock s)",))
    return system, section


def damped_linear_kicks() -> tuple[HybridSystem, Section]:
    """Three coordinates decaying at the rate d for one second, then kicked by a linear reset:
    a section of dimension 3 with its multipliers in closed form.

    State (x1, x2, x3, s), s' = 1 the time since the last kick, x' = -d x; parameters (d, a,
    theta, k, c, b). The guard ``kick`` (s = 1, rising) resets x -> R x + (b, 0, b), s -> 0, with

        R = [[a cos theta, -a sin theta, c], [a sin theta, a cos theta, 0], [0, 0, k]],

    so the map is P(z) = e^-d R z + (b, 0, b) and its multipliers are exactly e^-d a e^(+-i theta)
    (a complex pair) and e^-d k (real): the coupling c makes R non-normal without moving them.
    The spectral radius is e^-d max(|a|, |k|): the smallest rate d with rho <= rho_max is
    ln(max(|a|, |k|) / rho_max).
    """
    def flow_field(x, p):
        return ca.vertcat(-p[0] * x[0], -p[0] * x[1], -p[0] * x[2], 1.0)

    def kick(x, p):
        a, theta, k, c, b = (p[i] for i in range(1, 6))
        return ca.vertcat(a * ca.cos(theta) * x[0] - a * ca.sin(theta) * x[1] + c * x[2] + b,
                          a * ca.sin(theta) * x[0] + a * ca.cos(theta) * x[1],
                          k * x[2] + b, 0.0)

    run = Mode("run", flow_field, (Guard("kick", lambda x, p: x[3] - 1.0, RISING, next_mode="run", reset=kick),))
    system = HybridSystem("damped_linear_kicks",
                          (Variable("x1"), Variable("x2"), Variable("x3"), Variable("s", "s")),
                          (Variable("d", "1/s"), Variable("a"), Variable("theta", "rad"), Variable("k"),
                           Variable("c"), Variable("b")), {"run": run})
    section = Section("run", "kick", (Variable("x1"), Variable("x2"), Variable("x3")),
                      lambda z, p: ca.vertcat(z[0], z[1], z[2], 0.0), lambda x, p: x[:3],
                      removed=("flow direction (the clock s)",))
    return system, section


def ricker_census() -> tuple[HybridSystem, Section]:
    """A population x counted and reset once a year by the Ricker map x -> r x e^-x (the flow
    holds x; s' = 1 is the time since the last census). Parameter r.

    In closed form: the fixed point x* = ln r, multiplier 1 - ln r, period-doubling at r = e^2;
    past it a period-2 orbit (x1, x2) with x1 + x2 = 2 ln r and 2 ln(x1 / x2) = x1 - x2 (from
    x2 = r x1 e^-x1 and x1 = r x2 e^-x2), whose multiplier of P^2 is (1 - x1)(1 - x2). It falls
    from +1 at r = e^2 to -1 at the next doubling (r ~ 12.51).
    """
    def flow_field(x, p):
        return ca.vertcat(0.0, 1.0)

    year = Mode("year", flow_field, (
        Guard("census", lambda x, p: x[1] - 1.0, RISING, next_mode="year",
              reset=lambda x, p: ca.vertcat(p[0] * x[0] * ca.exp(-x[0]), 0.0)),
    ))
    system = HybridSystem("ricker_census", (Variable("x"), Variable("s", "yr")), (Variable("r"),), {"year": year})
    section = Section("year", "census", (Variable("x"),), lambda z, p: ca.vertcat(z[0], 0.0),
                      lambda x, p: x[0], removed=("flow direction (the clock s)",))
    return system, section
