"""Continuation of a fixed point in one parameter, with bifurcation events.

The branch is the zero set of F(z, lam) = P(z, lam) - z along one fixed mode
sequence; its derivatives come from the exact CasADi map:
dF/dz = J - I and dF/dlam = dP/dp[:, lam] (:meth:`PoincareMap.with_parameter_jacobian`).

* ``method="arclength"`` (pseudo-arclength, Keller): tangent predictor
  y + h t, corrector Newton on [F(y); t.(y - y_pred)] = 0, so the branch
  is followed around folds;
* ``method="natural"``: lam stepped, z predicted along dz/dlam =
  -(J - I)^-1 dP/dlam and corrected by Newton at fixed lam (stops at a fold).

Step-size control: a step whose corrector fails (no convergence, a map
error, a tangent turning by more than ``max_turn``) is halved, one that
converges in few iterations lets the next grow, up to ``max_step``; below
``min_step`` the continuation stops and says why.

After each accepted point the mode sequence is checked by an event-driven
simulation from the new fixed point; if the flow takes another sequence (or
a failure event), the change is bracketed by bisection, reported as a
``sequence_change`` event and the continuation stops: the map of the old
sequence is not the system's map beyond it.

Events between consecutive points (test functions, located by Brent's
method on points corrected onto the branch along the chord):

* ``fold`` - dlam/ds changes sign (a multiplier passes +1; fixed points
  appear/disappear);
* ``branch_point`` - det(J - I) changes sign without a fold (a real
  multiplier crosses +1 on a continuing branch);
* ``period_doubling`` - det(J + I) changes sign (a real multiplier crosses -1);
* ``neimark_sacker`` - a complex pair crosses the unit circle.

plus ``sequence_change`` (the flow leaves the followed mode sequence; the branch stops there;
:func:`continuation_across` goes on along the sequence the flow takes past it).
Each is a :class:`ContinuationEvent`; its ``stability`` is "lost", "gained" or "unchanged" in
the direction of travel, and ``as_dict()`` is its JSON form.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from scipy.optimize import brentq

from .fixed_points import fixed_point, newton
from .orbit import FixedPoint, NoFixedPoint, first_return
from .floquet import Multiplier, floquet_multipliers, is_stable, max_modulus
from .poincare import MapError, PoincareMap, poincare_map
from .simulate import SimulationError
from .system import HybridSystem, ModeSequence, Section, as_vector

UNIT_TOL = 1e-9   #: |lambda| within this of 1 counts as on the circle when counting unstable ones
REAL_TOL = 1e-9   #: |Im lambda| below this counts as real


class ContinuationError(RuntimeError):
    """The continuation could not start (the message says why)."""


#: The kinds of :class:`ContinuationEvent` (``branch_point_or_fold``: between two sweep points,
#: where a branch is not followed and the two cannot be told apart).
EVENT_KINDS = ("fold", "branch_point", "period_doubling", "neimark_sacker", "sequence_change",
               "branch_point_or_fold")


@dataclass(frozen=True)
class ContinuationEvent:
    """A bifurcation or a mode-sequence change located between two points of a branch."""

    kind: str                         # one of EVENT_KINDS
    parameter: str
    value: float                      # the parameter value where it is located
    multiplier: complex | None        # the critical multiplier (None for sequence_change)
    unstable_before: int
    unstable_after: int | None
    stability: str                    # "lost", "gained" or "unchanged" in the direction of travel
    bracket: tuple[float, float]
    located: bool                     # True: corrected onto the branch (Brent / bisection)
    z: tuple[float, ...] | None = None
    from_sequence: str | None = None  # sequence_change only: the followed sequence ...
    to_sequence: str | None = None    # ... and what the flow does instead

    def __post_init__(self):
        if self.kind not in EVENT_KINDS:
            raise ValueError(f"event kind {self.kind!r}; expected one of {EVENT_KINDS}")

    def as_dict(self) -> dict:
        """JSON form: the multiplier as {re, im, abs}; sequence_change's ``from``/``to``."""
        out = {"kind": self.kind, "parameter": self.parameter, "value": self.value,
               "multiplier": None if self.multiplier is None else
               {"re": self.multiplier.real, "im": self.multiplier.imag, "abs": abs(self.multiplier)},
               "unstable_before": self.unstable_before, "unstable_after": self.unstable_after,
               "stability": self.stability, "bracket": list(self.bracket), "located": self.located}
        if self.z is not None:
            out["z"] = list(self.z)
        if self.kind == "sequence_change":
            out["from"], out["to"] = self.from_sequence, self.to_sequence
        return out


@dataclass
class BranchPoint:
    parameter: float                 # lam
    z: np.ndarray
    durations: np.ndarray
    jacobian: np.ndarray             # dP/dz
    parameter_derivative: np.ndarray  # dP/dlam, (nz,)
    multipliers: list[Multiplier]
    tangent: np.ndarray | None = None    # unit (dz/ds, dlam/ds) in the direction of travel
    s: float = 0.0                   # arclength from the start (of the (z, lam) vector)
    iterations: int = 0

    @property
    def max_abs_multiplier(self) -> float:
        return max_modulus(self.multipliers)

    @property
    def stable(self) -> bool:
        return is_stable(self.multipliers)

    @property
    def unstable_count(self) -> int:
        return unstable_count(self.multipliers)

    @property
    def y(self) -> np.ndarray:
        return np.append(self.z, self.parameter)


@dataclass
class Branch:
    parameter: str
    parameter_index: int
    base_parameters: np.ndarray
    sequence: ModeSequence
    method: str
    points: list[BranchPoint] = field(default_factory=list)
    events: list[ContinuationEvent] = field(default_factory=list)
    stop_reason: str = ""
    #: at a sequence change: the branch's point bisected to the change (within ``locate_xtol``
    #: of it on the chord), the last one on ``sequence``, with its one-sided multipliers
    last_on_sequence: BranchPoint | None = None

    @property
    def values(self) -> np.ndarray:
        return np.array([pt.parameter for pt in self.points])

    @property
    def z(self) -> np.ndarray:
        return np.array([pt.z for pt in self.points])

    def events_of(self, kind: str) -> list[ContinuationEvent]:
        return [e for e in self.events if e.kind == kind]


def unstable_count(multipliers: Sequence[Multiplier]) -> int:
    return sum(1 for m in multipliers if m.modulus > 1.0 + UNIT_TOL)


def _det_shift(multipliers, shift: float) -> float:
    """Real part of prod(mu - shift) = det(J - shift I), from the multipliers."""
    return float(np.real(np.prod([m.value - shift for m in multipliers])))


def _complex_gap(multipliers) -> float | None:
    """|mu| - 1 of the complex multiplier (Im > 0) nearest the unit circle, or None."""
    gaps = [m.modulus - 1.0 for m in multipliers if m.value.imag > REAL_TOL]
    return min(gaps, key=abs) if gaps else None


def _complex_unstable(multipliers) -> int:
    return sum(1 for m in multipliers if abs(m.value.imag) > REAL_TOL and m.modulus > 1.0 + UNIT_TOL)


def _nearest(multipliers, target: complex | None) -> complex:
    if target is None:   # complex one nearest the circle
        cands = [m for m in multipliers if m.value.imag > REAL_TOL] or list(multipliers)
        return min(cands, key=lambda m: abs(m.modulus - 1.0)).value
    return min(multipliers, key=lambda m: abs(m.value - target)).value


def _stability(before: int, after: int) -> str:
    return "lost" if after > before else "gained" if after < before else "unchanged"


# -- the engine ---------------------------------------------------------------------------------

class _Problem:
    """F(z, lam) on one map, with the corrector steps."""

    def __init__(self, pmap: PoincareMap, p: np.ndarray, index: int, tol: float, max_iter: int):
        self.pmap, self.p, self.index = pmap, p.copy(), index
        self.tol, self.max_iter = tol, max_iter
        self.nz = pmap.section.nz

    def params(self, lam: float) -> np.ndarray:
        q = self.p.copy()
        q[self.index] = lam
        return q

    def evaluate(self, z, lam, durations):
        v = self.pmap.with_parameter_jacobian(z, self.params(lam), durations)
        return v.z_next - z, v.jacobian, v.parameter_jacobian[:, self.index], v.durations

    def point(self, z, lam, durations, iterations=0) -> BranchPoint:
        F, J, Pl, T = self.evaluate(z, lam, durations)
        return BranchPoint(float(lam), np.asarray(z, float).copy(), T, J, Pl, floquet_multipliers(J),
                           iterations=iterations)

    def converged(self, F, z) -> bool:
        return float(np.abs(F).max()) <= self.tol * max(1.0, float(np.abs(z).max()))

    def tangent(self, J, Pl, orient: np.ndarray) -> np.ndarray:
        """Unit null vector of [J - I, dP/dlam], with orient . t > 0."""
        A = np.hstack([J - np.eye(self.nz), Pl.reshape(-1, 1)])
        M = np.vstack([A, orient.reshape(1, -1)])
        rhs = np.zeros(self.nz + 1)
        rhs[-1] = 1.0
        try:
            t = np.linalg.solve(M, rhs)
        except np.linalg.LinAlgError:
            t = np.linalg.svd(A)[2][-1]
        t /= np.linalg.norm(t)
        return t if t @ orient >= 0 else -t

    def correct_arclength(self, y_pred, normal, durations):
        """Newton on [F; normal.(y - y_pred)] = 0; returns (z, lam, durations, iterations)."""
        y = y_pred.copy()
        nz = self.nz
        T = durations
        for it in range(1, self.max_iter + 1):
            F, J, Pl, T = self.evaluate(y[:nz], y[nz], T)
            g = float(normal @ (y - y_pred))
            if self.converged(F, y[:nz]) and abs(g) <= self.tol * max(1.0, float(np.abs(y).max())):
                return y[:nz], float(y[nz]), T, it - 1
            M = np.vstack([np.hstack([J - np.eye(nz), Pl.reshape(-1, 1)]), normal.reshape(1, -1)])
            dy = np.linalg.solve(M, -np.append(F, g))
            y = y + dy
            if not np.all(np.isfinite(y)):
                break
        F, J, Pl, T = self.evaluate(y[:nz], y[nz], T)
        if float(np.abs(F).max()) <= 10 * self.tol * max(1.0, float(np.abs(y[:nz]).max())):
            return y[:nz], float(y[nz]), T, self.max_iter   # at the noise floor of the integrator
        raise NoFixedPoint(f"arclength corrector did not converge in {self.max_iter} iterations "
                           f"(|F| = {float(np.abs(F).max()):.3e} at lam = {y[nz]:.12g})",
                           float(np.abs(F).max()))

    def correct_natural(self, z_pred, lam, durations):
        z, T, value, it = newton(self.pmap, z_pred, self.params(lam), durations, tol=self.tol,
                                 max_iter=self.max_iter)
        return z, float(lam), T, it


def continuation(system: HybridSystem, section: Section, parameters, parameter: str | int,
                 start, *, bounds: tuple[float, float], step: float = 0.1, direction: int = +1,
                 method: str = "arclength", min_step: float | None = None, max_step: float | None = None,
                 max_points: int = 500, tol: float = 1e-11, max_corrector_iter: int = 10,
                 max_turn_deg: float = 30.0, check_sequence: bool = True, locate: bool = True,
                 locate_xtol: float = 1e-10, t_max: float = 10.0, integrator: str = "cvodes",
                 integrator_options: dict | None = None,
                 on_point: Callable[[BranchPoint], None] | None = None) -> Branch:
    """Continue a fixed point in ``parameter`` until it leaves ``bounds`` (or cannot go on).

    ``start`` is a :class:`FixedPoint` (its sequence and durations are used)
    or a guess of the section coordinates (solved by :func:`fixed_point`
    first).  ``direction`` (+1/-1) is the initial sign of dlam/ds.  ``step``
    is the initial arclength step (method "arclength", in the units of
    (z, lam)) or parameter step (method "natural").  The branch stops at a
    bound (a last point placed on the bound), at a mode-sequence change, at
    ``max_points``, or when the step falls below ``min_step`` (default
    step/1e4); ``Branch.stop_reason`` says which. ``on_point`` is called with each point as it
    joins the branch (the start included), e.g. to report progress on a slow model.
    """
    if method not in ("arclength", "natural"):
        raise ValueError(f"method must be 'arclength' or 'natural', got {method!r}")
    if direction not in (1, -1):
        raise ValueError(f"direction must be +1 or -1, got {direction!r}")
    p = as_vector(parameters, system.np, "parameters")
    if isinstance(parameter, str):
        if parameter not in system.parameter_names:
            raise KeyError(f"{system.name}: unknown parameter {parameter!r}; known: {system.parameter_names}")
        index, name = system.parameter_names.index(parameter), parameter
    else:
        index, name = int(parameter), system.parameter_names[int(parameter)]
    lo, hi = sorted(map(float, bounds))
    if not (step > 0 and np.isfinite(step)):
        raise ValueError(f"step must be a positive finite number, got {step!r}")
    min_step = step * 1e-4 if min_step is None else float(min_step)
    max_step = step * 10.0 if max_step is None else float(max_step)

    if isinstance(start, FixedPoint):
        fp = start
        p = fp.parameters.copy()
    else:
        try:
            fp = fixed_point(system, section, p, start, t_max=t_max, check=False, integrator=integrator,
                             integrator_options=integrator_options)
        except NoFixedPoint as exc:
            raise ContinuationError(f"no fixed point to start from at {name} = {p[index]:g}: {exc}") from None
    lam0 = float(p[index])
    if not (lo - 1e-12 <= lam0 <= hi + 1e-12):
        raise ValueError(f"start value {name} = {lam0:g} is outside bounds [{lo:g}, {hi:g}]")
    pmap = poincare_map(system, section, fp.sequence, integrator, integrator_options)
    prob = _Problem(pmap, p, index, tol, max_corrector_iter)
    branch = Branch(name, index, p.copy(), fp.sequence, method)
    first = prob.point(fp.z, lam0, fp.durations)
    orient = np.zeros(prob.nz + 1)
    orient[-1] = direction
    first.tangent = prob.tangent(first.jacobian, first.parameter_derivative, orient)
    branch.points.append(first)
    if on_point is not None:
        on_point(first)
    cos_max = np.cos(np.radians(max_turn_deg))

    h = float(step)
    last_error = ""
    while True:
        a = branch.points[-1]
        if len(branch.points) >= max_points:
            branch.stop_reason = f"max_points = {max_points} reached at {name} = {a.parameter:.12g}"
            break
        if h < min_step:
            branch.stop_reason = (f"step size fell below min_step = {min_step:g} at {name} = "
                                  f"{a.parameter:.12g} (last failure: {last_error})")
            short = [(f"{tr.mode}[{tr.guard}]", float(d)) for tr, d in zip(fp.sequence, a.durations)
                     if d < 1e-4 * max(float(np.sum(a.durations)), 1e-300)]
            if method == "natural" and abs(a.tangent[-1]) < 0.1:
                branch.stop_reason += (f"; |dlam/ds| = {abs(a.tangent[-1]):.2g} there: a fold is near, "
                                       f"which natural-parameter continuation cannot pass (use method='arclength')")
            if short:
                branch.stop_reason += (f"; segment {short[0][0]} lasts only {short[0][1]:.3g} s there: "
                                       f"the orbit grazes a guard (a border collision ends this sequence)")
            break
        try:
            b = _step(prob, a, h, method, cos_max)
        except (NoFixedPoint, MapError, np.linalg.LinAlgError, _Rejected) as exc:
            last_error = str(exc)
            h /= 2
            continue
        # leaving the bounds: land the last point on the bound
        out_of_bounds = not (lo <= b.parameter <= hi)
        if out_of_bounds:
            bound = hi if b.parameter > hi else lo
            b_bound = _land_on(prob, a, b, bound)
            if b_bound is None:
                h /= 2
                last_error = f"could not land on the bound {name} = {bound:g}"
                continue
            b = b_bound
        if check_sequence:
            change = _sequence_change(system, section, prob, fp.sequence, b, t_max)
            if change is not None:
                event, branch.last_on_sequence = _locate_sequence_change(system, section, prob, fp.sequence, a, b,
                                                                         t_max, change, locate_xtol)
                branch.events.append(event)
                branch.stop_reason = (f"mode sequence changed near {name} = {event.value:.10g}: "
                                      f"{fp.sequence} -> {event.to_sequence}")
                break
        b.s = a.s + float(np.linalg.norm(b.y - a.y))
        branch.events.extend(_events_between(prob, name, a, b, locate, locate_xtol))
        branch.points.append(b)
        if on_point is not None:
            on_point(b)
        if out_of_bounds:
            branch.stop_reason = f"reached the bound {name} = {b.parameter:g}"
            break
        if b.iterations <= 3:
            h = min(h * 1.5, max_step)
        elif b.iterations > 6:
            h = max(h / 2, min_step)
    return branch


class _Rejected(RuntimeError):
    pass


def _step(prob: _Problem, a: BranchPoint, h: float, method: str, cos_max: float) -> BranchPoint:
    nz = prob.nz
    if method == "arclength":
        y_pred = a.y + h * a.tangent
        z, lam, T, it = prob.correct_arclength(y_pred, a.tangent, a.durations)
    else:
        dlam = h * np.sign(a.tangent[-1]) if a.tangent[-1] != 0 else h
        if abs(a.tangent[-1]) < 1e-12:
            raise _Rejected("dlam/ds = 0: a fold; natural-parameter continuation cannot pass it")
        dz_dlam = a.tangent[:nz] / a.tangent[-1]
        z, lam, T, it = prob.correct_natural(a.z + dlam * dz_dlam, a.parameter + dlam, a.durations)
    b = prob.point(z, lam, T, it)
    b.tangent = prob.tangent(b.jacobian, b.parameter_derivative, a.tangent)
    if float(a.tangent @ b.tangent) < cos_max:
        raise _Rejected(f"the tangent turned by {np.degrees(np.arccos(np.clip(a.tangent @ b.tangent, -1, 1))):.1f} deg "
                        f"in one step at {lam:.10g}")
    if method == "natural" and np.sign(b.tangent[-1]) != np.sign(a.tangent[-1]):
        raise _Rejected(f"dlam/ds changed sign between {a.parameter:.10g} and {lam:.10g}: a fold; "
                        f"natural-parameter continuation cannot pass it")
    return b


def _land_on(prob: _Problem, a: BranchPoint, b: BranchPoint, bound: float) -> BranchPoint | None:
    """The branch point at lam = bound between a and b (Newton at fixed lam from the chord)."""
    w = (bound - a.parameter) / (b.parameter - a.parameter)
    z0 = a.z + w * (b.z - a.z)
    try:
        z, lam, T, it = prob.correct_natural(z0, bound, a.durations)
    except (NoFixedPoint, MapError):
        return None
    pt = prob.point(z, lam, T, it)
    pt.tangent = prob.tangent(pt.jacobian, pt.parameter_derivative, a.tangent)
    return pt


# -- events -------------------------------------------------------------------------------------

def _on_chord(prob: _Problem, a: BranchPoint, b: BranchPoint):
    """theta -> the branch point corrected from a + theta (b - a) orthogonally to the chord."""
    chord = b.y - a.y
    normal = chord / np.linalg.norm(chord)
    cache: dict[float, BranchPoint] = {0.0: a, 1.0: b}

    def at(theta: float) -> BranchPoint:
        theta = float(theta)
        if theta not in cache:
            T = a.durations if theta < 0.5 else b.durations
            z, lam, T, it = prob.correct_arclength(a.y + theta * chord, normal, T)
            pt = prob.point(z, lam, T, it)
            pt.tangent = prob.tangent(pt.jacobian, pt.parameter_derivative, normal)
            cache[theta] = pt
        return cache[theta]

    return at, normal


def _events_between(prob: _Problem, name: str, a: BranchPoint, b: BranchPoint, locate: bool,
                    xtol: float) -> list[ContinuationEvent]:
    at, normal = _on_chord(prob, a, b)
    ta = prob.tangent(a.jacobian, a.parameter_derivative, normal)
    tb = prob.tangent(b.jacobian, b.parameter_derivative, normal)

    def tests(pt: BranchPoint, t=None) -> dict:
        t = prob.tangent(pt.jacobian, pt.parameter_derivative, normal) if t is None else t
        return {"fold": float(t[-1]), "branch_point": _det_shift(pt.multipliers, 1.0),
                "period_doubling": _det_shift(pt.multipliers, -1.0), "neimark_sacker": _complex_gap(pt.multipliers)}

    A, B = tests(a, ta), tests(b, tb)
    found = []
    fold = A["fold"] * B["fold"] < 0
    if fold:
        found.append(("fold", "fold", 1.0))
    if A["branch_point"] * B["branch_point"] < 0 and not fold:
        found.append(("branch_point", "branch_point", 1.0))
    if A["period_doubling"] * B["period_doubling"] < 0:
        found.append(("period_doubling", "period_doubling", -1.0))
    if _complex_unstable(a.multipliers) != _complex_unstable(b.multipliers) and \
            A["neimark_sacker"] is not None and B["neimark_sacker"] is not None:
        found.append(("neimark_sacker", "neimark_sacker", None))
    events = []
    for kind, test, target in found:
        value, pt, located = None, None, False
        if locate:
            def g(theta, test=test):
                v = tests(at(theta))[test]
                return np.nan if v is None else v
            try:
                theta = brentq(g, 0.0, 1.0, xtol=xtol, rtol=4 * np.finfo(float).eps, maxiter=100)
                pt, located = at(theta), True
            except (ValueError, RuntimeError, NoFixedPoint, MapError, np.linalg.LinAlgError):
                pt = None
        if pt is None:   # linear interpolation of the test function
            fa, fb = A[test], B[test]
            w = fa / (fa - fb)
            value = a.parameter + w * (b.parameter - a.parameter)
            mult = _nearest(a.multipliers if w < 0.5 else b.multipliers, target)
            z = (a.z + w * (b.z - a.z)).tolist()
        else:
            value, mult, z = pt.parameter, _nearest(pt.multipliers, target), pt.z.tolist()
        ua, ub = a.unstable_count, b.unstable_count
        events.append(ContinuationEvent(kind, name, float(value), complex(mult), ua, ub, _stability(ua, ub),
                                        (float(a.parameter), float(b.parameter)), located,
                                        tuple(float(v) for v in z)))
    events.sort(key=lambda e: (e.value - a.parameter) / (b.parameter - a.parameter)
                if b.parameter != a.parameter else 0.0)
    return events


def _sequence_change(system, section, prob, sequence, pt: BranchPoint, t_max) -> str | None:
    """None if the flow from pt takes ``sequence``, else a description of what it does."""
    try:
        traj = first_return(system, section, pt.z, prob.params(pt.parameter), t_max=t_max)
    except SimulationError as exc:
        return f"simulation: {exc}"
    if traj.sequence() != sequence:
        return str(traj.sequence())
    return None


def _locate_sequence_change(system, section, prob, sequence, a, b, t_max, change,
                            xtol) -> tuple[ContinuationEvent, BranchPoint]:
    """Bisect along the chord for the last point that keeps ``sequence``: the event, and that point."""
    at, _ = _on_chord(prob, a, b)
    t_ok, t_bad, to = 0.0, 1.0, change
    for _ in range(60):
        if t_bad - t_ok <= max(xtol, 1e-12):
            break
        mid = 0.5 * (t_ok + t_bad)
        try:
            pt = at(mid)
            c = _sequence_change(system, section, prob, sequence, pt, t_max)
        except (NoFixedPoint, MapError, np.linalg.LinAlgError) as exc:
            c = f"map: {exc}"
        if c is None:
            t_ok = mid
        else:
            t_bad, to = mid, c
    lam_ok = at(t_ok).parameter
    try:
        lam_bad = at(t_bad).parameter
    except (NoFixedPoint, MapError, np.linalg.LinAlgError):
        lam_bad = b.parameter
    ok = at(t_ok)
    return ContinuationEvent("sequence_change", prob.pmap.system.parameter_names[prob.index],
                             float(0.5 * (lam_ok + lam_bad)), None, a.unstable_count, None, "unchanged",
                             (float(lam_ok), float(lam_bad)), True, tuple(float(v) for v in ok.z),
                             from_sequence=str(sequence), to_sequence=to), ok


# -- across mode-sequence changes -----------------------------------------------------------------

@dataclass
class SequenceSwitch:
    """Where a piecewise branch passes from one mode sequence to the next.

    The map is only piecewise smooth there (a grazing guard, events reordering), so its
    Jacobian has two one-sided limits: ``multipliers_before`` at the last point on the old
    sequence (bisected to within the continuation's ``locate_xtol``), ``multipliers_after``
    at the first point of the new branch, ``parameter_after`` (just past the change by the
    switch offset). The two branches are not joined as if the map were smooth there.
    """

    event: ContinuationEvent
    parameter_before: float
    multipliers_before: list[Multiplier]
    parameter_after: float | None = None
    multipliers_after: list[Multiplier] | None = None
    note: str = ""                   # why no branch follows (no fixed point past it, ...), else ""

    def as_dict(self) -> dict:
        def mults(ms):
            return None if ms is None else [m.as_dict() for m in ms]
        return {"event": self.event.as_dict(), "parameter_before": self.parameter_before,
                "multipliers_before": mults(self.multipliers_before), "parameter_after": self.parameter_after,
                "multipliers_after": mults(self.multipliers_after), "note": self.note}


@dataclass
class PiecewiseBranch:
    """Branches of one orbit family on successive mode sequences (:func:`continuation_across`)."""

    branches: list[Branch]
    switches: list[SequenceSwitch]
    stop_reason: str

    @property
    def events(self) -> list[ContinuationEvent]:
        return [e for br in self.branches for e in br.events]


def continuation_across(system: HybridSystem, section: Section, parameters, parameter: str | int, start, *,
                        bounds: tuple[float, float], max_switches: int = 4, switch_offset: float | None = None,
                        **options) -> PiecewiseBranch:
    """:func:`continuation`, going on where the flow leaves the followed mode sequence.

    At a ``sequence_change`` event (bisected to the parameter where it happens), the orbit
    family is solved again just past the change, ``switch_offset`` further in the direction of
    travel (default 1e-3 of the step, in the parameter's units), by :func:`fixed_point` seeded
    from the last point on the old sequence: its seed simulation takes the sequence the flow
    takes there. The continuation goes on along that sequence with the same options. Up to
    ``max_switches`` switches; each is a :class:`SequenceSwitch` with both one-sided spectra. It
    stops (``stop_reason`` says why) at a bound, when a branch stops for another reason, or
    when no fixed point is found past a change (then the switch's ``note`` says so: the family
    may end there, e.g. at a border-collision fold).
    """
    if max_switches < 0:
        raise ValueError(f"max_switches must be >= 0, got {max_switches!r}")
    step = float(options.get("step", 0.1))
    offset = step * 1e-3 if switch_offset is None else float(switch_offset)
    if not (offset > 0 and np.isfinite(offset)):
        raise ValueError(f"switch_offset must be a positive finite number, got {switch_offset!r}")
    lo, hi = sorted(map(float, bounds))
    fp_options = {k: options[k] for k in ("t_max", "integrator", "integrator_options", "tol") if k in options}
    branches: list[Branch] = []
    switches: list[SequenceSwitch] = []
    current = start
    while True:
        br = continuation(system, section, parameters, parameter, current, bounds=bounds, **options)
        branches.append(br)
        last = br.events[-1] if br.events else None
        if last is None or last.kind != "sequence_change" or br.last_on_sequence is None:
            return PiecewiseBranch(branches, switches, br.stop_reason)
        ok = br.last_on_sequence
        switch = SequenceSwitch(last, ok.parameter, list(ok.multipliers))
        switches.append(switch)
        if len(switches) > max_switches:
            switch.note = f"max_switches = {max_switches} reached"
            return PiecewiseBranch(branches, switches, f"{br.stop_reason}; {switch.note}")
        heading = 1.0 if ok.tangent is None or ok.tangent[-1] >= 0 else -1.0
        lam_bad = last.bracket[1]
        lam = lam_bad + heading * offset
        if not (lo <= lam <= hi):
            switch.note = f"the bound is reached before {br.parameter} = {lam:.12g}, past the change"
            return PiecewiseBranch(branches, switches, f"{br.stop_reason}; {switch.note}")
        p = br.base_parameters.copy()
        p[br.parameter_index] = lam
        try:
            fp = fixed_point(system, section, p, ok.z, check=False, **fp_options)
        except (NoFixedPoint, SimulationError, MapError) as exc:
            switch.note = f"no fixed point at {br.parameter} = {lam:.12g} past the change: {exc}"
            return PiecewiseBranch(branches, switches, f"{br.stop_reason}; {switch.note}")
        if fp.sequence == br.sequence:
            switch.note = (f"at {br.parameter} = {lam:.12g}, past the change, Newton returned to the old sequence "
                           f"{br.sequence}: the family does not continue on {last.to_sequence}")
            return PiecewiseBranch(branches, switches, f"{br.stop_reason}; {switch.note}")
        switch.parameter_after, switch.multipliers_after = lam, list(fp.multipliers)
        options = {**options, "direction": int(heading)}
        parameters, current = p, fp


# -- events from a sweep (no branch, only neighbouring points) ------------------------------------

def events_between_points(name: str, lam_a: float, mults_a: Sequence[Multiplier], lam_b: float,
                          mults_b: Sequence[Multiplier]) -> list[ContinuationEvent]:
    """Crossings of the unit circle between two neighbouring converged sweep points.

    Located by linear interpolation of the test functions (a sweep has no
    branch to correct on).  A real multiplier crossing +1 is reported as
    ``branch_point_or_fold`` (a fold shows in a sweep as the end of
    existence, see the sweep's ``existence`` events).
    """
    out = []
    tests = [("branch_point_or_fold", _det_shift(mults_a, 1.0), _det_shift(mults_b, 1.0), 1.0),
             ("period_doubling", _det_shift(mults_a, -1.0), _det_shift(mults_b, -1.0), -1.0)]
    ga, gb = _complex_gap(mults_a), _complex_gap(mults_b)
    if _complex_unstable(mults_a) != _complex_unstable(mults_b) and ga is not None and gb is not None:
        tests.append(("neimark_sacker", ga, gb, None))
    ua, ub = unstable_count(mults_a), unstable_count(mults_b)
    for kind, fa, fb, target in tests:
        if fa * fb < 0:
            w = fa / (fa - fb)
            out.append(ContinuationEvent(kind, name, float(lam_a + w * (lam_b - lam_a)),
                                         complex(_nearest(mults_a if w < 0.5 else mults_b, target)),
                                         ua, ub, _stability(ua, ub), (float(lam_a), float(lam_b)), False))
    return out


# -- homotopy between two parameter vectors --------------------------------------------------------

@dataclass
class HomotopyStep:
    """One attempted step of :func:`homotopy`: s in [0, 1], whether Newton converged there."""

    s: float
    converged: bool
    z: np.ndarray | None = None
    max_abs_multiplier: float | None = None
    stable: bool | None = None
    sequence: str | None = None
    error: str | None = None

    def as_dict(self) -> dict:
        return {"s": self.s, "converged": self.converged,
                "z": None if self.z is None else [float(v) for v in self.z],
                "max_abs_multiplier": self.max_abs_multiplier, "stable": self.stable,
                "sequence": self.sequence, "error": self.error}


class HomotopyFailed(NoFixedPoint):
    """The homotopy stalled before s = 1; ``steps`` records every attempt."""

    def __init__(self, message: str, steps: list[HomotopyStep]):
        super().__init__(message)
        self.steps = steps


def homotopy(system: HybridSystem, section: Section, p_start, p_end, z_start, *, steps: int = 8,
             min_step: float = 1.0 / 256, check_end: bool = True, on_step=None, **fixed_point_options):
    """Carry a fixed point from parameters ``p_start`` to ``p_end`` along the straight line
    p(s) = (1 - s) p_start + s p_end, s from 0 to 1 (natural continuation in s).

    Every step is a Newton solve (:func:`fixed_point`, which follows mode-sequence changes and
    says so in its notes) warm-started from the previous converged point; a failed step is
    halved, down to ``min_step``, and a step that converges lets the next grow back (at most
    1/``steps``).  Stability is not required along the way: the path may cross unstable
    orbits.  ``on_step(step)`` is called after every attempt (e.g. to report progress).
    Returns ``(fixed point at p_end, [HomotopyStep, ...])``; raises
    :class:`HomotopyFailed` (with the steps) when the step falls below ``min_step``.
    """
    p0 = as_vector(p_start, system.np, "p_start")
    p1 = as_vector(p_end, system.np, "p_end")
    if steps < 1:
        raise ValueError(f"steps = {steps!r} must be >= 1")
    if not 0.0 < min_step <= 1.0:
        raise ValueError(f"min_step = {min_step!r} must be in (0, 1]")
    z = as_vector(z_start, section.nz, "z_start")
    s, h_max = 0.0, 1.0 / steps
    h = h_max
    record: list[HomotopyStep] = []
    fp: FixedPoint | None = None
    while s < 1.0:
        s_try = min(1.0, s + h)
        last = s_try >= 1.0
        try:
            fp = fixed_point(system, section, (1.0 - s_try) * p0 + s_try * p1, z,
                             check=check_end and last, **fixed_point_options)
        except (NoFixedPoint, MapError, SimulationError) as exc:
            record.append(HomotopyStep(s_try, False, error=f"{type(exc).__name__}: {exc}"))
            if on_step is not None:
                on_step(record[-1])
            h /= 2.0
            if h < min_step:
                raise HomotopyFailed(f"homotopy stalled at s = {s:.6g} (step {h:.3g} < min_step {min_step:.3g}); "
                                     f"last error: {record[-1].error}", record) from None
            continue
        record.append(HomotopyStep(s_try, True, fp.z.copy(), fp.max_abs_multiplier, fp.stable, str(fp.sequence)))
        if on_step is not None:
            on_step(record[-1])
        s, z = s_try, fp.z
        h = min(h_max, 2.0 * h)
    return fp, record
