"""The robot's trajectory.csv states what the ground does, and its physics is checked from the CSV alone.

Two hops of the vertical gait are simulated once per contact model and the table is read back
with the csv module; every check below uses only its columns. From the model and its parameters
the tests read just the constants the laws are stated with: the total mass m and gravity g
(Pinocchio's), mu (``friction``) and, for the compliant ground, v_s (``slip_speed``) and the
Hunt-Crossley k and alpha.

Tolerances.

* Pinned sticking toes: |toe velocity| <= 1e-9 m/s and |toe z| <= 1e-9 m (the impact zeroes the
  toe's velocity and the constraint holds its acceleration at 0; what is left is the integrator's
  drift, ~1e-11 here).
* Compliant sticking toes: |u_t| <= SLIDING_RATIO v_s is the definition of "stick". Their normal
  velocity is *not* small: it is the rate of the ground's compression, the landing speed
  (0.63 m/s here) decaying to 0 as the toe sinks in. What is small is the normal travel: the
  penetration -z stays within [0, 5 mm] (stated tolerance; 2.6 mm at the peak force, 1.5 body
  weights), F_z >= 0 (a toe rising faster than 1/alpha feels no force: the ground never pulls),
  and F_z = k delta^1.5 max(1 - alpha u_z, 0) holds row by row (to 1e-9 relative, the CSV's 12
  digits).
* Sliding toes: the regularised law F_t = -mu F_z u_t / sqrt(|u_t|^2 + v_s^2) holds row by row
  (1e-9 relative), and then F_t = -mu F_z u_t / |u_t| within the fraction 1 - 7/sqrt(50) = 1.005 %
  of mu F_z that |u_t| > 7 v_s guarantees (ground.py says "1 %").
* Momentum balances between events, on samples of one segment (same mode), EDGE samples clear of
  its ends. The table samples each segment on a uniform grid of ``dense_points`` points, spacing
  h = duration / (dense_points - 1): 1.6e-5 ... 3.8e-4 s pinned (200 points), 1.5e-7 ... 6.5e-5 s
  compliant (1000 points: its friction transients are ~1e-4 s). The central difference
  (X_{i+1} - X_{i-1}) / 2h of a momentum is the mean force over [t_{i-1}, t_{i+1}], which is the
  force at t_i only to O(h^2): the plain residual m dv/dt - F_i - m g is h^2/6 F'' (measured up
  to 0.05 N pinned, 0.4 N compliant). The tests compare with Simpson's mean
  (F_{i-1} + 4 F_i + F_{i+1}) / 6 of the same columns instead, exact to O(h^4 F'''') for smooth
  forces; measured <= 0.0062 N / 0.0012 N m pinned and 0.0080 N / 0.0015 N m compliant (kinks of
  the motor model and the friction transients, not the CSV's 12 digits, set this). Tolerance
  1e-3 m g = 0.061 N for the force and 1e-3 m g x 0.2 m (about the hips' fore-aft offset,
  0.21 m) = 0.012 N m for the torque: 7x the largest residual, and ~1/3000 of what a sign error
  (183 N) or one toe's force read at another toe (>= 32 N m) leaves
  (test_balance_catches_a_wrong_sign_or_a_wrong_toe).
* The velocity columns are the rates of the position columns (CoM, toes), by the same scheme,
  to 1e-4 m/s.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest

from robots.minitaur.ground import SLIDING_RATIO
from robots.minitaur.hybrid import hybrid_of
from robots.registry import get_model
from studies.jobs.simulate import run_simulation

#: Samples per segment: the compliant ground's friction transients (time constant
#: m v_s / (mu F_n) ~ 1e-4 s) need the finer grid.
PINNED_POINTS, COMPLIANT_POINTS = 200, 1000
#: Samples skipped at each end of a segment (a central difference never straddles an event).
EDGE = 3
#: The compliant vertical gait at this stance threshold pronks and its toes slide.
COMPLIANT_SETTINGS = {"stance_compression": 0.0065}
PINNED_STICK_TOL = 1e-9          #: m/s and m
PENETRATION_MAX = 5e-3           #: m
LAW_RTOL = 1e-9                  #: relative, the CSV's 12 significant digits
LEVER = 0.2                      #: m, the torque tolerance's arm
KINEMATIC_TOL = 1e-4            #: m/s


@dataclass(frozen=True)
class Run:
    rows: list[dict]
    legs: list[str]
    mass: float
    gravity: np.ndarray
    params: dict

    @property
    def force_tol(self) -> float:
        return 1e-3 * self.mass * float(np.linalg.norm(self.gravity))

    @property
    def torque_tol(self) -> float:
        return self.force_tol * LEVER


def _run(tmp_path_factory, contact: str, settings: dict, dense_points: int) -> Run:
    model = get_model("minitaur", gait="tripedal-vertical", contact=contact)
    params = model.resolve(settings)
    out = tmp_path_factory.mktemp(contact)
    result = run_simulation(model, params, hops=2, out_dir=out, dense_points=dense_points, animation=False)
    assert result["status"] == "stopped", result["stopped"]
    pm = hybrid_of(model).pin_model
    with open(out / "trajectory.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    legs = [c[: -len("_contact")] for c in rows[0] if c.endswith("_contact")]
    return Run(rows, legs, pin.computeTotalMass(pm), np.array(pm.gravity.linear), dict(params))


@pytest.fixture(scope="module")
def pinned(tmp_path_factory):
    return _run(tmp_path_factory, "pinned", {}, PINNED_POINTS)


@pytest.fixture(scope="module")
def compliant(tmp_path_factory):
    return _run(tmp_path_factory, "compliant", COMPLIANT_SETTINGS, COMPLIANT_POINTS)


# -- reading the table -------------------------------------------------------------------------
def vec(row, pattern: str) -> np.ndarray:
    return np.array([float(row[pattern.format(a)]) for a in "xyz"])


def force(row, leg):
    return vec(row, leg + "_force_{}_N")


def ground_toes(mode: str) -> set[str]:
    """The toes on the ground in a mode name of either model (pinned "LF+RB", compliant "LF+RB/LF")."""
    toes = mode.split("/")[0]
    return set() if toes in ("flight", "air") else set(toes.split("+"))


def segments(rows) -> list[list[dict]]:
    """Runs of rows of one mode with increasing time (an event repeats its time: a new segment)."""
    out = []
    for r in rows:
        if out and out[-1][-1]["mode"] == r["mode"] and float(r["time_s"]) > float(out[-1][-1]["time_s"]):
            out[-1].append(r)
        else:
            out.append([r])
    return out


def balance_residuals(run: Run, force_of=force):
    """Per interior sample: m (v_{i+1} - v_{i-1}) / 2h - (Simpson mean of sum F) - m g and
    (L_{i+1} - L_{i-1}) / 2h - (Simpson mean of sum (p - c) x F), stacked (n x 3 each)."""
    lin, ang = [], []
    for seg in segments(run.rows):
        if len(seg) < 2 * EDGE + 3:
            continue
        t = np.array([float(r["time_s"]) for r in seg])
        v = np.array([vec(r, "com_v{}_m_s") for r in seg])
        L = np.array([vec(r, "L_{}_kg_m2_s") for r in seg])
        F = np.array([sum(force_of(r, leg) for leg in run.legs) for r in seg])
        T = np.array([sum(np.cross(vec(r, leg + "_toe_{}_m") - vec(r, "com_{}_m"), force_of(r, leg))
                          for leg in run.legs) for r in seg])
        i = np.arange(EDGE, len(seg) - EDGE)
        two_h = (t[i + 1] - t[i - 1])[:, None]
        assert np.all(two_h > 0)
        simpson = lambda X: (X[i - 1] + 4 * X[i] + X[i + 1]) / 6
        lin.append(run.mass * (v[i + 1] - v[i - 1]) / two_h - simpson(F) - run.mass * run.gravity)
        ang.append((L[i + 1] - L[i - 1]) / two_h - simpson(T))
    return np.vstack(lin), np.vstack(ang)


# -- both models -------------------------------------------------------------------------------
@pytest.mark.parametrize("which", ["pinned", "compliant"])
def test_columns_and_contact_labels_follow_the_mode(which, request):
    run = request.getfixturevalue(which)
    header = list(run.rows[0])
    for leg in run.legs:
        for col in (f"{leg}_force_x_N", f"{leg}_contact", f"{leg}_toe_z_m", f"{leg}_toe_vy_m_s"):
            assert col in header
    for col in ("com_x_m", "com_vz_m_s", "L_x_kg_m2_s", "L_z_kg_m2_s", "electrical_power_W"):
        assert col in header
    labels = {"pinned": {"flight", "stick"}, "compliant": {"flight", "stick", "slip"}}[which]
    for r in run.rows:
        on = ground_toes(r["mode"])
        for leg in run.legs:
            assert r[f"{leg}_contact"] in labels
            assert (r[f"{leg}_contact"] != "flight") == (leg in on), (r["time_s"], r["mode"], leg)
            if leg not in on:                                   # no ground, no force
                assert np.all(force(r, leg) == 0.0)
    assert len(segments(run.rows)) > 6


@pytest.mark.parametrize("which", ["pinned", "compliant"])
def test_momentum_balances_between_events(which, request):
    run = request.getfixturevalue(which)
    lin, ang = balance_residuals(run)
    assert len(lin) > 1000
    assert np.abs(lin).max() <= run.force_tol, np.abs(lin).max()
    assert np.abs(ang).max() <= run.torque_tol, np.abs(ang).max()


@pytest.mark.parametrize("which", ["pinned", "compliant"])
def test_velocity_columns_are_the_rates_of_the_position_columns(which, request):
    """com_v = d com/dt and toe_v = d toe/dt, by the same central difference vs Simpson's mean
    (KINEMATIC_TOL: the swinging toes' fast motion leaves up to 3e-5 m/s)."""
    run = request.getfixturevalue(which)
    pairs = [("com_{}_m", "com_v{}_m_s")] + [(f"{leg}_toe_{{}}_m", f"{leg}_toe_v{{}}_m_s") for leg in run.legs]
    worst = 0.0
    for seg in segments(run.rows):
        if len(seg) < 2 * EDGE + 3:
            continue
        t = np.array([float(r["time_s"]) for r in seg])
        i = np.arange(EDGE, len(seg) - EDGE)
        two_h = (t[i + 1] - t[i - 1])[:, None]
        for position, velocity in pairs:
            x = np.array([vec(r, position) for r in seg])
            u = np.array([vec(r, velocity) for r in seg])
            res = (x[i + 1] - x[i - 1]) / two_h - (u[i - 1] + 4 * u[i] + u[i + 1]) / 6
            worst = max(worst, float(np.abs(res).max()))
    assert worst <= KINEMATIC_TOL


# -- pinned ------------------------------------------------------------------------------------
def test_pinned_sticking_toes_do_not_move(pinned):
    n = 0
    for r in pinned.rows:
        for leg in pinned.legs:
            if r[f"{leg}_contact"] == "stick":
                n += 1
                assert np.abs(vec(r, leg + "_toe_v{}_m_s")).max() <= PINNED_STICK_TOL, (r["time_s"], leg)
                assert abs(float(r[f"{leg}_toe_z_m"])) <= PINNED_STICK_TOL, (r["time_s"], leg)
    assert n > 500


def test_balance_catches_a_wrong_sign_or_a_wrong_toe(pinned):
    """The balance is not vacuous: the ground's force with the wrong sign, or one toe's force read
    at another toe, breaks it by far more than its tolerance."""
    flipped = lambda r, leg: -force(r, leg) if leg == "LF" else force(r, leg)
    lin, ang = balance_residuals(pinned, flipped)
    assert np.abs(lin).max() > 100 * pinned.force_tol
    a, b = pinned.legs[0], pinned.legs[-1]
    swapped = lambda r, leg: force(r, {a: b, b: a}.get(leg, leg))
    lin, ang = balance_residuals(pinned, swapped)
    assert np.abs(lin).max() <= pinned.force_tol                 # the sum is the same ...
    assert np.abs(ang).max() > 100 * pinned.torque_tol           # ... its moment is not


# -- compliant ---------------------------------------------------------------------------------
def tangential(r, leg):
    return vec(r, leg + "_toe_v{}_m_s")[:2], force(r, leg)


def test_compliant_sticking_toes_creep_and_sink_only(compliant):
    p = compliant.params
    vs, k, alpha = p["slip_speed"], p["ground_stiffness"], p["ground_damping"]
    n = 0
    for r in compliant.rows:
        for leg in compliant.legs:
            if r[f"{leg}_contact"] != "stick":
                continue
            n += 1
            u = vec(r, leg + "_toe_v{}_m_s")
            delta, fz = -float(r[f"{leg}_toe_z_m"]), float(r[f"{leg}_force_z_N"])
            assert math.hypot(u[0], u[1]) <= SLIDING_RATIO * vs           # the definition of stick
            assert -1e-9 <= delta <= PENETRATION_MAX, (r["time_s"], leg, delta)
            assert fz >= 0.0                                              # the ground never pulls
            law = k * max(delta, 0.0) ** 1.5 * max(1.0 - alpha * u[2], 0.0)
            assert fz == pytest.approx(law, rel=LAW_RTOL, abs=1e-9)
    assert n > 1000


def test_compliant_sliding_toes_carry_coulomb_friction(compliant):
    mu, vs = compliant.params["friction"], compliant.params["slip_speed"]
    cone = 1.0 - SLIDING_RATIO / math.hypot(SLIDING_RATIO, 1.0)    # 1.005e-2 at SLIDING_RATIO = 7
    slid, loaded = 0, 0
    for r in compliant.rows:
        for leg in compliant.legs:
            label = r[f"{leg}_contact"]
            if label == "flight":
                continue
            ut, f = tangential(r, leg)
            speed = float(np.hypot(*ut))
            # the regularised law, every ground toe
            assert f[:2] == pytest.approx(-mu * f[2] * ut / math.hypot(speed, vs), rel=LAW_RTOL, abs=1e-9)
            assert (label == "slip") == (speed > SLIDING_RATIO * vs)
            if label == "slip":
                slid += 1
                loaded += f[2] > 1.0
                assert np.linalg.norm(f[:2] + mu * f[2] * ut / speed) <= cone * mu * f[2] + 1e-9
    assert slid > 50 and loaded > 50                              # the toes do slide, under load
