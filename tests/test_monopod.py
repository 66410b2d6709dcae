"""The planar fore-aft AD monopod: reduction to the vertical hopper, and a fore-aft orbit."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from robots.model import ParameterError
from robots.templates import hopper, monopod
from stability import NoFixedPoint, fixed_point

MODEL = monopod.model()
HOPPER = hopper.model()

#: A gain and damping at which the orbit is physical (leg compression 0.127 m < rest length 0.18 m).
KT, C = 3.0, 11.9


def params(**overrides):
    return MODEL.resolve({"kt": KT, "c": C, **overrides})


def stance_accelerations(par):
    """An independent (NumPy) stance vector field of the monopod."""
    m, k, c, kt, L0, g = (par[n] for n in ("mass", "k", "c", "kt", "rest_length", "gravity"))
    omega = math.sqrt(k / m)

    def rhs(_t, s):
        x, y, vx, vy, xf = s
        dx = x - xf
        r = math.hypot(dx, y)
        rdot = (dx * vx + y * vy) / r
        x1, x2 = r - L0, rdot / omega
        a = -(c / m) * rdot - (k / m) * x1 + kt * x2 / math.hypot(x1, x2)
        return [vx, vy, a * dx / r, a * y / r - g, 0.0]

    return rhs


def numpy_return_map(z, par):
    """Apex -> apex by closed-form flight and a SciPy stance integration (independent of CasADi)."""
    y, vx = z
    L0, g, th = par["rest_length"], par["gravity"], par["touchdown_angle"]
    y_td = L0 * math.cos(th)
    t_fall = math.sqrt(2 * (y - y_td) / g)
    s0 = [vx * t_fall, y_td, vx, -g * t_fall, vx * t_fall + L0 * math.sin(th)]

    def liftoff(_t, s):
        return math.hypot(s[0] - s[4], s[1]) - L0

    liftoff.terminal, liftoff.direction = True, 1
    sol = solve_ivp(stance_accelerations(par), (0, 2.0), s0, method="DOP853", rtol=1e-12, atol=1e-13,
                    events=liftoff)
    _, y_lo, vx_lo, vy_lo, _ = sol.y_events[0][0]
    return np.array([y_lo + vy_lo**2 / (2 * g), vx_lo])


@pytest.fixture(scope="module")
def vertical():
    par = params(touchdown_angle=0.0)
    hp = HOPPER.resolve(monopod.hopper_parameters(par))
    fh = fixed_point(HOPPER.system, HOPPER.section, HOPPER.vector(hp), HOPPER.initial_guess(hp))
    fm = fixed_point(MODEL.system, MODEL.section, MODEL.vector(par), MODEL.initial_guess(par))
    return par, hp, fh, fm


def test_vertical_monopod_is_the_hopper(vertical):
    par, hp, fh, fm = vertical
    assert hp["stance_gravity"] == 1.0
    assert fm.z[0] == pytest.approx(fh.z[0] + par["rest_length"], abs=1e-9)
    assert fm.z[1] == pytest.approx(0.0, abs=1e-12)
    lam_h = fh.multipliers[0].value.real
    values = sorted(m.value.real for m in fm.multipliers)
    assert values[0] == pytest.approx(lam_h, abs=1e-7)
    # the map is diagonal at vx = 0: the mirror symmetry x -> -x makes y' even and vx' odd in vx
    J = fm.jacobian
    assert abs(J[0, 1]) < 1e-9 and abs(J[1, 0]) < 1e-9
    assert J[0, 0] == pytest.approx(lam_h, abs=1e-7)
    assert fm.period == pytest.approx(fh.period, abs=1e-9)


def test_vertical_monopod_fore_aft_multiplier(vertical):
    """The other multiplier: a speed perturbation d vx at apex lands with the foot under the mass.

    Linearised about the vertical orbit, the fore-aft offset xi = x - x_foot obeys
    xi'' = (a_r(t) / r(t)) xi in stance with xi(0) = 0, xi'(0) = d vx (the leg length and
    its rate change only at second order, so the vertical motion and the liftoff time do
    not change), and vx is constant in flight: mu = xi'(T_stance) / xi'(0).
    """
    par, hp, fh, fm = vertical
    m, k, c, kt, L0, g = (par[n] for n in ("mass", "k", "c", "kt", "rest_length", "gravity"))
    omega = math.sqrt(k / m)

    def rhs(_t, s):
        chi, chid, xi, xid = s
        x1, x2 = chi, chid / omega
        a_r = -(c / m) * chid - (k / m) * chi + kt * x2 / math.hypot(x1, x2)
        return [chid, a_r - g, xid, a_r / (L0 + chi) * xi]

    def liftoff(_t, s):
        return s[0]

    liftoff.terminal, liftoff.direction = True, 1
    v_td = math.sqrt(2 * g * fh.z[0])
    sol = solve_ivp(rhs, (0, 2.0), [0.0, -v_td, 0.0, 1.0], method="DOP853", rtol=1e-12, atol=1e-13,
                    events=liftoff)
    mu = sol.y_events[0][0][3]
    assert fm.jacobian[1, 1] == pytest.approx(mu, rel=1e-7)
    assert fm.multipliers[0].value.real == pytest.approx(mu, rel=1e-7)
    # > 1: with the foot under the mass, a forward push grows (the inverted pendulum falls over)
    assert mu > 1
    print(f"\nmonopod theta_td = 0, kt = {KT}, c = {C}: apex {fm.z[0]:.6f} m, multipliers "
          f"{lam_h_str(fh)} (vertical, = hopper) and {mu:.6f} (fore-aft)")


def lam_h_str(fh):
    return f"{fh.multipliers[0].value.real:.6f}"


@pytest.fixture(scope="module")
def fore_aft():
    par = params(touchdown_angle=0.1)
    return par, fixed_point(MODEL.system, MODEL.section, MODEL.vector(par), MODEL.initial_guess(par))


def test_fore_aft_fixed_point_exists_and_is_checked(fore_aft):
    par, fp = fore_aft
    y, vx = fp.z
    assert vx > 0.1 and par["rest_length"] * math.cos(0.1) < y < 0.3
    assert fp.checks["residual"] < 1e-10
    assert fp.checks["jacobian_fd_max_rel_err"] < 1e-5
    assert fp.checks["jacobian_saltation_max_rel_err"] < 1e-8
    assert fp.checks["map_vs_simulation_max_abs_err"] < 1e-9
    assert not fp.checks["piecewise_smooth"]
    # independent physics: a NumPy/SciPy return map returns to the same point
    assert np.abs(numpy_return_map(fp.z, par) - fp.z).max() < 1e-8
    # the orbit: a nearly symmetric stance about the vertical; the ground must pull at the end
    d = monopod.diagnostics(fp.orbit, par)
    assert d["liftoff_angle_rad"] == pytest.approx(-0.1, abs=5e-3)
    assert 0 < d["max_leg_compression"] < par["rest_length"]
    assert d["ground_must_pull"] == (d["min_leg_force"] < 0)
    assert d["mean_forward_speed"] > 0


def test_fore_aft_speed_is_unstable_under_fixed_angle_stepping(fore_aft):
    """A result, not a wish: at these (robot-scale, low-speed) parameters the fore-aft speed
    of fixed-angle stepping is unstable; the height mode stays close to the hopper's."""
    par, fp = fore_aft
    values = [m.value for m in fp.multipliers]
    assert all(abs(v.imag) < 1e-12 for v in values)
    mu, lam = values[0].real, values[1].real
    assert mu > 10 and not fp.stable
    vertical_lam = 0.7571425  # the hopper's multiplier at kt = 3, c = 11.9 (test above)
    assert lam == pytest.approx(vertical_lam, abs=2e-3)
    print(f"\nmonopod theta_td = 0.1, kt = {KT}, c = {C}: (y, vx) = ({fp.z[0]:.6f} m, {fp.z[1]:.6f} m/s), "
          f"multipliers {mu:.4f}, {lam:.6f}")


def test_collapse_is_reported_not_hidden():
    # kt = 5 at c = 11.9: the hopper's orbit compresses the leg beyond its rest length (0.19 m > 0.18 m);
    # the planar monopod's mass then reaches the ground, and the search says so.
    par = params(kt=5.0, touchdown_angle=0.1)
    with pytest.raises(NoFixedPoint, match="reached the ground"):
        fixed_point(MODEL.system, MODEL.section, MODEL.vector(par), [0.44, 0.2])


def test_parameters_and_section():
    with pytest.raises(ParameterError, match="kt"):
        MODEL.resolve({})
    with pytest.raises(ParameterError, match="touchdown_angle"):
        MODEL.resolve({"kt": 3.0, "touchdown_angle": 2.0})
    assert MODEL.section.coordinate_names == ["y", "vx"]
    removed = " ".join(MODEL.section.removed)
    for word in ("flow direction", "cyclic", "x_foot"):
        assert word in removed
    (ylo, yhi), (vlo, vhi) = MODEL.search_range(params())
    assert ylo > 0.18 * math.cos(0.1) and vlo < 0.194 < vhi
