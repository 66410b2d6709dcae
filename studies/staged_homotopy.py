"""Carry the robot's orbit from one gait to another in stages: one group of parameters at a time.

``python -m studies.staged_homotopy [--from tripedal-vertical] [--to tripedal-fore-aft] [--out FILE]``

Where the straight-line homotopy of ``tripedal fixed-point --from-gait`` stalls, this says which
parameters are the obstacle: stage 1 moves the controller constants and rest lengths (the
source's leg angles kept), stage 2 the touchdown and liftoff angles.  Every step is printed; a
stage that stalls ends the run (exit 3) with the furthest point reached.  If both stages
finish, the target's orbit is solved and cross-checked by :func:`find_robot_orbit` and its
report written to ``--out``.
"""
from __future__ import annotations

import argparse
import json
import sys
import time

from robots.registry import get_model
from stability.continuation import HomotopyFailed, homotopy
from studies.jsonio import json_safe
from studies.robot_orbits import ROBOT_INTEGRATOR, check_homotopy_pair, find_robot_orbit


def _is_angle(name: str) -> bool:
    return name.startswith("touchdown_angle") or name.startswith("liftoff_angle")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m studies.staged_homotopy", description=__doc__.split("\n\n")[0])
    ap.add_argument("--from", dest="source", default="tripedal-vertical")
    ap.add_argument("--to", dest="target", default="tripedal-fore-aft")
    ap.add_argument("--calibration", default="voltage", choices=("voltage", "template"))
    ap.add_argument("--steps", type=int, default=8)
    ap.add_argument("--out", help="the target orbit's report (JSON), if it is reached")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    src = get_model("minitaur", gait=args.source, calibration=args.calibration)
    dst = get_model("minitaur", gait=args.target, calibration=args.calibration)
    check_homotopy_pair(dst, src, args.source)
    ps, pd = src.resolve({}), dst.resolve({})
    names = list(dst.system.parameter_names)
    fp, _ = find_robot_orbit(src, ps, check=False, report=False)
    print(f"{args.source} orbit: max |multiplier| {fp.max_abs_multiplier:.4f} ({time.perf_counter() - t0:.0f} s)",
          flush=True)
    middle = {n: (ps[n] if _is_angle(n) else pd[n]) for n in names}
    opts = dict(tol=1e-11, t_max=dst.max_period, integrator="cvodes", integrator_options=dict(ROBOT_INTEGRATOR))

    def report(step):
        state = f"converged, max |multiplier| {step.max_abs_multiplier:.4f}" if step.converged else \
            f"failed ({(step.error or '')[:90]})"
        print(f"  s = {step.s:.4f}: {state}", flush=True)

    z = fp.z
    for label, a, b in (("stage 1: controller constants and rest lengths", ps, middle),
                        ("stage 2: touchdown and liftoff angles", middle, pd)):
        changed = [n for n in names if a[n] != b[n]]
        print(f"{label}: {', '.join(changed) or 'nothing to change'}", flush=True)
        if not changed:
            continue
        try:
            fp, _ = homotopy(dst.system, dst.section, dst.vector(a), dst.vector(b), z, steps=args.steps,
                             check_end=False, on_step=report, **opts)
        except HomotopyFailed as exc:
            print(f"{label} stalled: {str(exc)[:300]}", flush=True)
            return 3
        z = fp.z
        print(f"{label} done: max |multiplier| {fp.max_abs_multiplier:.4f} ({time.perf_counter() - t0:.0f} s)",
              flush=True)
    fp, rep = find_robot_orbit(dst, pd, seed=z)
    print(f"{args.target} orbit: max |multiplier| {fp.max_abs_multiplier:.4f}, stable {fp.stable}, fore-aft "
          f"speed {rep['fore_aft_speed']:.4f} m/s", flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(json_safe(rep), f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
