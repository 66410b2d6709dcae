"""stability.dop853: SciPy's DOP853 steps as CasADi calls, checked against SciPy's own solver,
against finite differences of the step, and inside the event-driven simulation."""
import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import DOP853

from stability import FALLING, Guard, HybridSystem, Mode, Variable, simulate
from stability.dop853 import DOP853Functions, DOP853Solver, SensitivityStep
from stability.system import FastFunction

x = ca.SX.sym("x", 3)
p = ca.SX.sym("p", 2)
#: a damped, forced, nonlinear oscillator with a third state (no closed form; steps of all sizes)
F_EXPR = ca.vertcat(x[1], -p[0] * ca.sin(x[0]) - p[1] * x[1] + 0.3 * ca.cos(x[2]), 1.0 + 0.5 * x[1] ** 2)
F = ca.Function("f", [x, p], [F_EXPR])
G = ca.Function("g", [x, p], [ca.vertcat(x[0] - 0.2, x[1] * x[0], x[2] - 3.0)])
P = np.array([9.0, 0.4])
Y0 = np.array([1.2, -0.3, 0.0])


@pytest.mark.parametrize("rtol, max_step, agree", [(1e-10, 0.05, 1e-12), (1e-6, np.inf, 1e-8)])
def test_the_steps_are_scipys_dop853_steps(rtol, max_step, agree):
    """Same tableau, error norm, step-size control (rejections included) and dense output: the two
    solvers take the same steps, so times and states agree along the whole run. (The error
    estimate is a sum that cancels to ~1e-10 of its terms, so its rounding, which differs with the
    order of summation, moves the step sizes by ~1e-10 relative: at a loose tolerance the states
    then differ by about the local error, ``agree``.)"""
    fast = FastFunction(F)
    ours = DOP853Solver(DOP853Functions(F, G, 4), fast, P, 0.0, Y0, 6.0, rtol=rtol, atol=1e-12, max_step=max_step)
    ref = DOP853(lambda t, y: fast(y, P), 0.0, Y0, 6.0, rtol=rtol, atol=1e-12, max_step=max_step)
    steps = 0
    while ref.status == "running":
        assert ref.step() is None and ours.step() is None
        steps += 1
        assert ours.t == pytest.approx(ref.t, rel=1e-9, abs=1e-13)
        np.testing.assert_allclose(ours.y, ref.y, rtol=0, atol=agree)
        grid = np.linspace(ours.t_old, ours.t, 7)
        np.testing.assert_allclose(ours.dense_output()(grid), ref.dense_output()(grid), rtol=0, atol=agree)
        # the dense output ends on the step's states, and the guard samples are the guards at it
        # on the step's quarter points
        dense = ours.dense_output()
        np.testing.assert_allclose(dense(ours.t), ours.y, rtol=0, atol=1e-14)
        states = dense(np.linspace(ours.t_old, ours.t, 5)[1:]).T
        expected = np.array([np.asarray(G(s, P)).reshape(-1) for s in states])
        np.testing.assert_allclose(ours.guard_samples(), expected, rtol=0, atol=1e-13)
    assert ours.status == "finished" and ours.t == 6.0
    assert steps > 20


def test_a_step_that_is_too_small_fails_like_scipy():
    """y' = y^2 from y = 1 blows up at t = 1: the step size shrinks to the spacing of floats."""
    y = ca.SX.sym("y")
    blow = ca.Function("blow", [y, ca.SX.sym("p")], [y ** 2])
    solver = DOP853Solver(DOP853Functions(blow), FastFunction(blow), [0.0], 0.0, [1.0], 2.0, rtol=1e-8,
                          atol=1e-10, max_step=np.inf)
    message = None
    while solver.status == "running":
        message = solver.step()
    assert solver.status == "failed" and "step size" in message and 0.99 < solver.t < 1.001
    with pytest.raises(RuntimeError, match="status is 'failed'"):
        solver.step()


@pytest.mark.parametrize("n_par", [0, 2])
def test_the_sensitivity_step_is_the_derivative_of_the_discrete_step(n_par):
    """Internal differentiation: Theta carried through one step equals central differences of
    the step map (y, p) -> y_new at the same step size (states and, with n_par, parameters)."""
    fns = DOP853Functions(F, dense=False)
    derivatives = ca.Function("df", [x, p], [F_EXPR, ca.jacobian(F_EXPR, x), ca.jacobian(F_EXPR, p)])
    h = 0.07

    def step(y, pv):
        f0 = np.asarray(F(y, pv)).reshape(-1)
        return fns.step(y, f0, h, pv, 1e-10, 1e-12)[0].copy()

    _, _, K = fns.step(Y0, np.asarray(F(Y0, P)).reshape(-1), h, P, 1e-10, 1e-12)
    columns = 3 + n_par
    theta0 = np.zeros((3, columns))
    theta0[:, :3] = np.eye(3)
    theta, err = SensitivityStep(derivatives, columns, n_par)(Y0, K.copy(), theta0, h, P, 1e-10, 1e-12)
    assert 0 < err < 1e3
    eps = 1e-6
    fd = np.zeros((3, columns))
    for j in range(3):
        e = np.zeros(3)
        e[j] = eps
        fd[:, j] = (step(Y0 + e, P) - step(Y0 - e, P)) / (2 * eps)
    for j in range(n_par):
        e = np.zeros(2)
        e[j] = eps
        fd[:, 3 + j] = (step(Y0, P + e) - step(Y0, P - e)) / (2 * eps)
    np.testing.assert_allclose(theta, fd, rtol=1e-7, atol=1e-9)


def _drag_ball():
    """A kicked ball with quadratic air drag (no closed form: its flight is integrated)."""
    def field(x, p):
        return ca.vertcat(x[1], -p[0] - p[3] * x[1] * ca.fabs(x[1]))

    air = Mode("air", field, (
        Guard("impact", lambda x, p: x[0], FALLING, next_mode="air",
              reset=lambda x, p: ca.vertcat(x[0], -p[1] * x[1] + p[2])),
        Guard("apex", lambda x, p: x[1], FALLING, next_mode="air"),
    ))
    return HybridSystem("drag_ball", (Variable("h", "m"), Variable("v", "m/s")),
                        (Variable("g"), Variable("e"), Variable("b"), Variable("c")), {"air": air})


def test_the_simulation_finds_the_same_events_with_either_stepper():
    """The event-driven simulation on the compiled-step DOP853 (default) and on SciPy's DOP853:
    the same mode sequence, event times and states."""
    system = _drag_ball()
    pv = [9.81, 0.8, 1.5, 0.05]
    a, b = (simulate(system, [1.0, 0.0], pv, "air", t_max=4.0, start_guard="apex", method=m)
            for m in ("DOP853", "scipy-DOP853"))
    assert a.sequence() == b.sequence() and len(a.events) >= 6
    np.testing.assert_allclose([e.time for e in a.events], [e.time for e in b.events], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.array([e.state_after for e in a.events]),
                               np.array([e.state_after for e in b.events]), rtol=0, atol=1e-10)


def test_an_unknown_method_is_named():
    with pytest.raises(ValueError, match="method must be one of"):
        simulate(_drag_ball(), [1.0, 0.0], [9.81, 0.8, 1.5, 0.05], "air", t_max=1.0, method="euler")


def test_the_guards_at_a_time_are_the_guards_of_the_dense_output():
    """``guards_at(t)`` (one CasADi call: interpolant and guards, used by the event search) gives
    the guards of ``dense_output()(t)`` anywhere in the step, its ends included."""
    fast = FastFunction(F)
    solver = DOP853Solver(DOP853Functions(F, G, 4), fast, P, 0.0, Y0, 6.0, rtol=1e-9, atol=1e-12, max_step=0.3)
    for _ in range(5):
        assert solver.step() is None
        dense = solver.dense_output()
        for t in np.linspace(solver.t_old, solver.t, 6):
            np.testing.assert_allclose(solver.guards_at(t), np.asarray(G(dense(t), P)).reshape(-1),
                                       rtol=0, atol=1e-13)
    with pytest.raises(ValueError, match="without guards"):
        DOP853Solver(DOP853Functions(F), fast, P, 0.0, Y0, 1.0, rtol=1e-9, atol=1e-12, max_step=0.3).guards_at(0.0)


def test_small_step_functions_are_expanded_and_agree_with_the_graph():
    """A step around a small SX vector field is expanded to one SX function (2-2.5x faster in
    CasADi's VM); it computes what the MX graph computes, to rounding, and a large or compiled
    vector field is left as the graph."""
    import stability.dop853 as dop
    fns = DOP853Functions(F, dense=False)
    assert fns.step.fn.class_name() == "SXFunction"
    f0 = np.asarray(F(Y0, P)).reshape(-1)
    ours = [np.array(o) for o in fns.step(Y0, f0, 0.05, P, 1e-10, 1e-12)]
    graph = DOP853Functions(F, dense=False)
    old, dop.EXPAND_MAX_INSTRUCTIONS = dop.EXPAND_MAX_INSTRUCTIONS, 0   # nothing counts as small
    try:
        graph = DOP853Functions(F, dense=False)
    finally:
        dop.EXPAND_MAX_INSTRUCTIONS = old
    assert graph.step.fn.class_name() == "MXFunction"
    for a, b in zip(ours, graph.step(Y0, f0, 0.05, P, 1e-10, 1e-12)):
        np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("y0, pv, interval, max_step", [
    (Y0, P, 6.0, np.inf),                           # the oscillator: 0.01 d0 / d1 and the order-8 step
    (Y0, P, 6.0, 0.004),                            # capped by max_step
    (Y0, P, 1e-5, np.inf),                          # capped by the interval
    (np.array([0.0, 0.0, 0.0]), P, 6.0, np.inf),    # d0 < 1e-5: h0 = 1e-6
    (np.array([1e-9, -2e-9, 1e-9]), np.array([0.0, 0.0]), 6.0, np.inf),   # tiny state, f ~ 0.3: d0 < 1e-5
    (np.array([1.2, -0.3, 50.0]), np.array([0.01, 0.0]), 6.0, np.inf),    # slow: (0.01 / max(d1, d2))^(1/8)
    (np.array([2.5, 1e-4, 3.0]), np.array([400.0, 0.0]), 6.0, np.inf),    # stiff spring from rest: d2 > d1
    (np.array([3.0, 0.02, 1e-3]), np.array([2000.0, 50.0]), 6.0, np.inf),
    # found by a random search (mutation run): here d2 > d1 decides the step
    (np.array([0.00015208201459477157, -1.5391112122295312, 23.455493238001434]),
     np.array([43.63295785765759, 8.279159394670351]), 6.0, np.inf),
])
def test_the_initial_step_is_scipys(y0, pv, interval, max_step):
    """``initial_step`` against SciPy's own ``select_initial_step`` (order 7 for DOP853's error
    estimator), on states and limits that reach each of its branches."""
    from scipy.integrate._ivp.common import select_initial_step

    from stability.dop853 import initial_step
    fast = FastFunction(F)
    for rtol, atol in ((1e-10, 1e-12), (1e-6, 1e-9), (1e-3, 1e-6), (6.388147573167859e-07, 4.077880949334371e-07)):
        f0 = np.asarray(fast(y0, pv)).copy()
        ours = initial_step(fast, y0, pv, f0, interval, max_step, rtol, atol)
        ref = select_initial_step(lambda t, y: np.asarray(fast(y, pv)).copy(), 0.0, y0, interval, max_step, f0,
                                  1, 7, rtol, atol)
        assert ours == pytest.approx(ref, rel=1e-12), (rtol, atol)
    assert initial_step(fast, y0, pv, np.asarray(fast(y0, pv)).copy(), 0.0, max_step, 1e-8, 1e-10) == 0.0


def test_a_flow_at_rest_starts_with_scipys_smallest_step():
    """f = 0 (d1 = d2 = 0): SciPy's max(1e-6, h0 * 1e-3) branch."""
    from scipy.integrate._ivp.common import select_initial_step

    from stability.dop853 import initial_step
    y = ca.SX.sym("y", 2)
    rest = FastFunction(ca.Function("rest", [y, ca.SX.sym("p")], [0 * y]))
    y0 = np.array([1.0, 2.0])
    f0 = np.zeros(2)
    ref = select_initial_step(lambda t, yy: np.zeros(2), 0.0, y0, 5.0, np.inf, f0, 1, 7, 1e-8, 1e-10)
    assert initial_step(rest, y0, [0.0], f0, 5.0, np.inf, 1e-8, 1e-10) == pytest.approx(ref, rel=1e-12)


def test_the_steps_from_a_later_start_and_a_start_at_the_end():
    """From t0 = 2 s the solver takes SciPy's steps too (the interval is t_bound - t0), and a
    solver whose start is its end is finished at once (SciPy's convention)."""
    fast = FastFunction(F)
    ours = DOP853Solver(DOP853Functions(F, G, 4), fast, P, 2.0, Y0, 5.0, rtol=1e-8, atol=1e-12, max_step=np.inf)
    ref = DOP853(lambda t, y: fast(y, P), 2.0, Y0, 5.0, rtol=1e-8, atol=1e-12, max_step=np.inf)
    for _ in range(5):
        assert ref.step() is None and ours.step() is None
        assert ours.t == pytest.approx(ref.t, rel=1e-9)
    done = DOP853Solver(DOP853Functions(F, G, 4), fast, P, 5.0, Y0, 5.0, rtol=1e-8, atol=1e-12, max_step=np.inf)
    assert done.status == "finished"
    short = DOP853Solver(DOP853Functions(F, G, 4), fast, P, 2.0, Y0, 2.00001, rtol=1e-8, atol=1e-12, max_step=np.inf)
    assert short.step() is None and short.t == 2.00001 and short.status == "finished"   # one step: the interval


def test_the_error_norm_is_scipys():
    """``error_norm`` from the squared norms of the 5th- and 3rd-order estimates, against SciPy's
    ``DOP853._estimate_error_norm`` formula written out; zero only when both are zero."""
    from stability.dop853 import error_norm
    for h, e5, e3, n in ((0.1, 4.0, 0.0, 3), (-0.2, 0.0, 9.0, 2), (1e-3, 2.5, 7.0, 5), (0.5, 0.0, 0.0, 4)):
        expected = 0.0 if e5 == 0 and e3 == 0 else abs(h) * e5 / math.sqrt((e5 + 0.01 * e3) * n)
        assert error_norm(h, e5, e3, n) == pytest.approx(expected, rel=1e-15, abs=0)
    assert error_norm(0.1, 4.0, 0.0, 3) > 0


def test_a_constant_flow_starts_with_scipys_step():
    """A constant vector field (d2 = 0 while d1 > 0: a toe moving at constant speed) takes SciPy's
    (0.01 / d1)^(1/8) branch, not its at-rest branch."""
    from scipy.integrate._ivp.common import select_initial_step

    from stability.dop853 import initial_step
    y = ca.SX.sym("y", 2)
    const = FastFunction(ca.Function("const", [y, ca.SX.sym("p")], [ca.DM([1.0, -2.0]) + 0 * y]))
    y0, f0 = np.array([0.3, 0.5]), np.array([1.0, -2.0])
    ref = select_initial_step(lambda t, yy: f0.copy(), 0.0, y0, 5.0, np.inf, f0, 1, 7, 1e-8, 1e-10)
    assert initial_step(const, y0, [0.0], f0, 5.0, np.inf, 1e-8, 1e-10) == pytest.approx(ref, rel=1e-12)


@pytest.mark.parametrize("rtol, atol", [(1e-10, 1e-12), (1e-8, 1e-8), (1e-6, 0.0)])
def test_the_sensitivity_steps_error_is_its_own_dop853_estimate(rtol, atol):
    """The error norm of Theta's step against the same estimate written in NumPy: Theta's stages
    dK_s = A(y_s) (Theta + h sum_j a_sj dK_j) from df/dx at the step's stage states, then SciPy's
    E5/E3 combination scaled by atol + max(|Theta|, |Theta_new|) rtol and DOP853's norm. At
    rtol = atol = 1e-8 with |Theta| ~ 1 the two terms of the scale are equal, so a wrong sign
    there shows."""
    from scipy.integrate._ivp import dop853_coefficients as dc

    from stability.dop853 import error_norm
    fns = DOP853Functions(F, dense=False)
    jac = ca.Function("A", [x, p], [ca.jacobian(F_EXPR, x)])
    derivatives = ca.Function("df", [x, p], [F_EXPR, ca.jacobian(F_EXPR, x), ca.jacobian(F_EXPR, p)])
    h = 0.05
    _, _, K = fns.step(Y0, np.asarray(F(Y0, P)).reshape(-1), h, P, rtol, atol)
    K = np.array(K)
    theta0 = np.eye(3) + 0.1
    theta, err = SensitivityStep(derivatives, 3, 0)(Y0, K.copy(), theta0, h, P, rtol, atol)
    dK = []
    for s in range(dc.N_STAGES):
        ys = Y0 + h * sum(dc.A[s, j] * K[:, j] for j in range(s))
        ths = theta0 + h * sum(dc.A[s, j] * dK[j] for j in range(s))
        dK.append(np.asarray(jac(ys, P)) @ ths)
    theta_np = theta0 + h * sum(dc.B[j] * dK[j] for j in range(dc.N_STAGES))
    np.testing.assert_allclose(theta, theta_np, rtol=1e-12, atol=1e-14)
    scale = atol + np.maximum(np.abs(theta0), np.abs(theta_np)) * rtol
    e5 = float(np.sum((sum(dc.E5[j] * dK[j] for j in range(dc.N_STAGES)) / scale) ** 2))
    e3 = float(np.sum((sum(dc.E3[j] * dK[j] for j in range(dc.N_STAGES)) / scale) ** 2))
    assert err == pytest.approx(error_norm(h, e5, e3, 9), rel=1e-8)
