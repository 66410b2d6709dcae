"""``tripedal``: the command line, a thin layer over the Python API.

Exit codes: 0 success; 2 bad input (unknown model or parameter, a value
that is NaN or out of range, a malformed --vary); 3 no periodic orbit
(Newton failed or none exists at these parameters).  JSON goes to stdout;
messages and errors go to stderr, one line, no traceback.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

#: The robot's default force calibration on the command line: the SDK's Open Loop function
#: "uses voltage control" (paper, Appendix A); under "template" the legs fold at the paper's gains.
DEFAULT_CALIBRATION = "voltage"

#: Hops the robot is simulated from its start pose before its last apex seeds Newton.
ROBOT_SETTLING_HOPS = 20

EXIT_BAD_INPUT = 2
EXIT_NO_ORBIT = 3

EPILOG = """\
examples:
  tripedal fixed-point hopper --set kt=3.0
  tripedal fixed-point hopper --set kt=5.5 --set c=11.9 --json
  tripedal fixed-point slip --set touchdown_angle=68 --all --json
  tripedal sweep hopper --vary kt=1:8:15 --set c=11.9 --out out/kt-sweep
  tripedal simulate hopper --set kt=5.5 --hops 20 --out out/sim
  tripedal figures --out out/figures --only kt1
  tripedal parameters hopper        (lists a model's parameters, units, defaults)
  tripedal info minitaur --gait tripedal-vertical
  tripedal fixed-point minitaur --gait tripedal-vertical --set kst=6.5 --json
  tripedal simulate minitaur --gait tripedal-vertical --set kst=6.5 --hops 10 --out out/robot
  tripedal anchor --gait tripedal-vertical --kst 5.5:7.5:5 --out out/anchor
  tripedal continuation hopper --set kt=2 --set c=11.9 --parameter kt --to 7.5
  tripedal cache info               (compiled functions: where, how many, which compiler)
  tripedal bench --quick            (rerun the benchmarks, print the ratios)
"""


class UsageError(ValueError):
    """Bad command-line input; reported on one line, exit code 2."""


def parse_sets(items: list[str] | None) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep or not name.strip() or not value.strip():
            raise UsageError(f"--set expects NAME=VALUE, got {item!r}")
        out[name.strip()] = value.strip()
    return out


def _model_options(args) -> dict:
    """The robot's build options from the command line (None = the model's default)."""
    options = {"gait": getattr(args, "gait", None), "calibration": getattr(args, "calibration", None)}
    leg = getattr(args, "missing_leg", None)
    if leg is not None:
        options["missing_leg"] = None if leg.lower() == "none" else leg
    if args.model != "minitaur":
        given = [f"--{k.replace('_', '-')}" for k, v in options.items() if v is not None]
        if given:
            raise UsageError(f"{', '.join(given)} only apply to the minitaur, not to {args.model!r}")
        return {}
    if options["calibration"] is None:
        options["calibration"] = DEFAULT_CALIBRATION
    return {k: v for k, v in options.items() if v is not None or (k == "missing_leg" and leg is not None)}


def _model(args):
    from robots.registry import get_model

    try:
        return get_model(args.model, **_model_options(args))
    except ValueError as exc:   # a bad gait file or option: names it
        if isinstance(exc, UsageError):
            raise
        raise UsageError(str(exc)) from None


def _model_and_params(args):
    model = _model(args)
    return model, model.resolve(parse_sets(args.set))


def _print_json(obj) -> None:
    json.dump(obj, sys.stdout, indent=2, allow_nan=False)
    sys.stdout.write("\n")


def _human_orbit(report: dict) -> str:
    lines = [f"{report['model']}: periodic orbit along {' -> '.join(s['mode'] + '[' + s['guard'] + ']' for s in report['mode_sequence'])}"]
    units = report.get("section_units", {})
    for name, value in report["section"].items():
        lines.append(f"  section {name:>12s} = {value:.10g} {units.get(name, '')}")
    lines.append(f"  apex height         = {report['apex_height']:.10g} m")
    lines.append(f"  period              = {report['period']:.10g} s")
    mults = ", ".join(f"{m['re']:.8g}{m['im']:+.3g}j" if m["im"] else f"{m['re']:.8g}" for m in report["multipliers"])
    lines.append(f"  multipliers         = {mults}   ({'stable' if report['stable'] else 'UNSTABLE'})")
    lines.append(f"  removed by section  = {'; '.join(report['trivial_multipliers_removed'])}")
    c = report["checks"]
    lines.append(f"  checks: residual {c['residual']:.2e}, Jacobian vs central FD {c['jacobian_fd_max_rel_err']:.2e}, "
                 f"vs saltation product {c.get('jacobian_saltation_max_rel_err') or float('nan'):.2e}, "
                 f"map vs simulation {c['map_vs_simulation_max_abs_err']:.2e}")
    if c.get("piecewise_smooth"):
        lines.append(f"  WARNING: simultaneous events {c['simultaneous_events']}: the map is only piecewise smooth here")
    for key, value in (report.get("physics") or {}).items():
        shown = f"{value:.6g}" if isinstance(value, float) else value
        lines.append(f"  {key:<20s}= {shown}")
    flags = report.get("physics") or {}
    if flags.get("unphysical"):
        lines.append("  FLAG: unphysical orbit - the body would reach the ground (compression beyond the rest length)")
    if flags.get("ground_must_pull"):
        lines.append("  FLAG: the leg force goes negative in stance - the ground would have to pull")
    for note in report.get("notes", []):
        lines.append(f"  note: {note}")
    return "\n".join(lines)


def cmd_fixed_point(args) -> int:
    from studies.orbits import find_all_orbits, find_orbit, orbit_report

    model, params = _model_and_params(args)
    if args.from_gait and model.name != "minitaur":
        raise UsageError(f"--from-gait applies to the minitaur only, not to {model.name!r}")
    if model.name == "minitaur":
        if args.all:
            raise UsageError("--all is for the templates; the robot's orbit is found from its settled pronk")
        from studies.robot_orbits import find_robot_orbit, format_report

        if args.from_gait:
            from robots.model import ParameterError
            from robots.registry import get_model
            from studies.robot_orbits import reach_by_homotopy

            from studies.robot_orbits import check_homotopy_pair

            options = {**_model_options(args), "gait": args.from_gait}
            try:
                source = get_model("minitaur", **options)
                check_homotopy_pair(model, source, f"--from-gait {args.from_gait}")
            except ValueError as exc:
                raise UsageError(str(exc) if str(exc).startswith("--from-gait") else
                                 f"--from-gait {args.from_gait!r}: {exc}") from None
            print(f"tripedal: minitaur: the {args.from_gait} orbit (settled pronk + Newton), carried to "
                  f"{args.gait or 'the default gait'} by homotopy, then the cross-checks (several minutes)",
                  file=sys.stderr)
            try:
                fp, report = reach_by_homotopy(model, params, source, source.resolve(parse_sets(args.set)),
                                               source_label=args.from_gait, hops_to_settle=ROBOT_SETTLING_HOPS)
            except ValueError as exc:
                if isinstance(exc, ParameterError):
                    raise
                raise UsageError(str(exc)) from None
        else:
            print(f"tripedal: minitaur: settling {ROBOT_SETTLING_HOPS} hops, then Newton with the exact Jacobian "
                  f"and the cross-checks (a few minutes)", file=sys.stderr)
            fp, report = find_robot_orbit(model, params, hops_to_settle=ROBOT_SETTLING_HOPS)
        if args.json:
            _print_json(report)
        else:
            print(format_report(fp, report))
        return 0
    if args.all:
        found = find_all_orbits(model, params)
        reports = [orbit_report(model, params, fp) for fp in found]
        if args.json:
            _print_json({"fixed_points": reports})
        else:
            for r in reports:
                print(_human_orbit(r))
        if not found:
            print(f"tripedal: {model.name}: no fixed point found in {model.search_range(params)}", file=sys.stderr)
            return EXIT_NO_ORBIT
        return 0
    fp = find_orbit(model, params)
    report = orbit_report(model, params, fp)
    if args.json:
        _print_json(report)
    else:
        print(_human_orbit(report))
    return 0


def cmd_sweep(args) -> int:
    from studies.sweeps import parse_vary, run_sweep

    try:
        varies = [parse_vary(v) for v in args.vary]
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    fixed = parse_sets(args.set)
    model = _model(args)
    for name, _ in varies:
        model.parameter(name)
    model.resolve({**fixed, **{name: values[0] for name, values in varies}})
    from studies.sweeps import SweepMismatch

    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    if args.scheduler is not None:
        from stability.sweep_dask import check_address

        if args.workers is not None:
            raise UsageError(f"--workers {args.workers} and --scheduler {args.scheduler}: give one "
                             f"(on a scheduler the cluster's workers run the sweep)")
        try:
            check_address(args.scheduler, label="--scheduler")
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    try:
        summary = run_sweep(args.model, varies, fixed, args.out, workers=args.workers, progress=not args.quiet,
                            command=" ".join(sys.argv), model_options=_model_options(args),
                            scheduler=args.scheduler)
    except (SweepMismatch, ConnectionError, ModuleNotFoundError) as exc:   # ...or no dask / no scheduler
        raise UsageError(str(exc)) from None
    print(f"tripedal: sweep done: {summary.get('converged', '?')} converged, {summary.get('failed', '?')} failed, "
          f"{summary.get('reused', 0)} reused from a previous run -> {args.out}", file=sys.stderr)
    return 0


def _study_gains(args):
    """--kst START:STOP:COUNT and --workers of the robot studies (anchor, cot), checked."""
    from studies.sweeps import parse_vary

    try:
        _, kst = parse_vary(f"kst={args.kst}")
    except ValueError as exc:
        raise UsageError(f"--kst {args.kst!r}: {exc}") from None
    if args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    return kst


def _write_study(out_dir, name: str, result: dict) -> Path:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.json"
    path.write_text(json.dumps(result, indent=1, allow_nan=False) + "\n")
    return path


def cmd_anchor(args) -> int:
    from studies.anchor import anchor_study, format_anchor

    kst = _study_gains(args)
    calibrations = ("voltage", "template") if args.calibration == "both" else (args.calibration,)
    try:
        from robots.registry import get_model

        get_model("minitaur", gait=args.gait, calibration=calibrations[0])
    except ValueError as exc:
        raise UsageError(f"--gait {args.gait!r}: {exc}") from None
    print(f"tripedal: anchor: robot orbits at {len(kst)} gains x {len(calibrations)} calibration(s) "
          f"(minutes each; resumable in {args.out})", file=sys.stderr)
    result = anchor_study(args.gait, kst, args.out, calibrations, workers=args.workers, progress=not args.quiet)
    _write_study(args.out, "anchor", result)
    out = Path(args.out)
    from paper_figures.anchor import draw_anchor

    files = draw_anchor(result, out / "anchor")
    if args.json:
        _print_json(result)
    else:
        print(format_anchor(result))
    print(f"tripedal: anchor: {out / 'anchor.json'}, {', '.join(str(f) for f in files)}", file=sys.stderr)
    return 0


def cmd_continuation(args) -> int:
    from robots.model import ParameterError
    from studies.continuation_job import format_continuation, run_continuation

    model, params = _model_and_params(args)
    model.parameter(args.parameter)
    if args.step is not None and not args.step > 0:
        raise UsageError(f"--step must be > 0, got {args.step}")
    try:
        result = run_continuation(args.model, args.parameter, args.to, parse_sets(args.set),
                                  model_options=_model_options(args), step=args.step, method=args.method,
                                  out=args.out)
    except (KeyError, ValueError) as exc:
        if isinstance(exc, ParameterError):
            raise
        raise UsageError(str(exc).strip("'\"")) from None
    if args.json:
        _print_json(result)
    else:
        print(format_continuation(result))
    return 0


def cmd_cot(args) -> int:
    from studies.cot_study import cot_study, format_cot

    kst = _study_gains(args)
    print(f"tripedal: cot: robot orbits of 2 fore-aft gaits at {len(kst)} gains (minutes each; resumable in "
          f"{args.out})", file=sys.stderr)
    result = cot_study(kst, args.out, args.calibration, workers=args.workers, progress=not args.quiet)
    path = _write_study(args.out, "cot", result)
    print(f"tripedal: cot: {path}", file=sys.stderr)
    if args.json:
        _print_json(result)
    else:
        print(format_cot(result))
    return 0


def cmd_simulate(args) -> int:
    from studies.simulation import run_simulation

    model, params = _model_and_params(args)
    if args.hops < 1:
        raise UsageError(f"--hops must be >= 1, got {args.hops}")
    if model.name == "minitaur":
        from studies.robot_simulation import run_robot_simulation

        result = run_robot_simulation(model, params, hops=args.hops, out_dir=args.out)
    else:
        result = run_simulation(model, params, hops=args.hops, out_dir=args.out)
    if args.json:
        _print_json(result)
    else:
        print(f"{model.name}: {len(result['apex_heights'])} apexes, stopped: {result['stopped']}")
        if model.name == "minitaur":
            print(f"  gait {result['gait']}, calibration {result['calibration']}, fore-aft speed "
                  f"{result['fore_aft_speed']:.4f} m/s, yaw drift {result['yaw_drift']:.4f} rad")
        for i, h in enumerate(result["apex_heights"], 1):
            print(f"  apex {i:3d}: {h:.6f} m")
        if args.out:
            print(f"  wrote {', '.join(result['files'])}")
    return 0


def cmd_figures(args) -> int:
    import paper_figures

    try:
        paths = paper_figures.generate(Path(args.out), only=args.only or None, progress=not args.quiet,
                                       robot_data=args.robot_data)
    except (KeyError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    for p in paths:
        print(p)
    return 0


def cmd_info(args) -> int:
    if args.model != "minitaur":
        raise UsageError(f"info knows the robot only: MODEL must be minitaur, got {args.model!r} "
                         f"(for a template, try `tripedal parameters {args.model}`)")
    from robots.minitaur.gaits import DEFAULT, GaitError
    from studies.robot_info import format_info, robot_info

    missing = DEFAULT if args.missing_leg is None else (None if args.missing_leg.lower() == "none" else args.missing_leg)
    try:
        info = robot_info(args.gait, missing)
    except GaitError as exc:
        raise UsageError(str(exc)) from None
    if args.json:
        _print_json(info)
    else:
        print(format_info(info))
    return 0


def cmd_parameters(args) -> int:
    model = _model(argparse.Namespace(model=args.model, gait=args.gait))
    rows = [{"name": p.name, "unit": p.unit, "default": p.default, "description": p.description}
            for p in model.parameters]
    if args.json:
        _print_json(rows)
    else:
        for r in rows:
            default = "required" if r["default"] is None else f"{r['default']:g}"
            print(f"  {r['name']:<16s} {default:>10s} {r['unit']:<8s} {r['description']}")
    return 0


def cmd_cache(args) -> int:
    from stability import compiled

    if args.action == "clear":
        removed = compiled.clear_cache()
        print(f"tripedal: removed {removed} entries from {compiled.cache_dir()}")
        return 0
    info = compiled.cache_info()
    if args.json:
        _print_json(info)
        return 0
    compiler = (f"{info['compiler']} ({info['compiler_version']})" if info["compiler"]
                else "none found: every function runs in CasADi's virtual machine")
    print(f"directory  : {info['directory']}")
    print(f"entries    : {info['entries']}")
    print(f"size       : {info['bytes'] / 1e6:.2f} MB")
    print(f"compiler   : {compiler}")
    print(f"policy     : {info['policy']} (${compiled.COMPILE_ENV}: 0 never, 1 always, auto = functions of at "
          f"least {compiled.AUTO_MIN_INSTRUCTIONS} instructions)")
    return 0


def cmd_bench(args) -> int:
    from studies.bench import format_report, run

    result = run(quick=args.quick, log=None if args.json else lambda msg: print(f"tripedal: bench: {msg}",
                                                                               file=sys.stderr, flush=True))
    if args.json:
        _print_json(result)
    else:
        print(format_report(result))
    return 0


def _check_compile_environment() -> None:
    """A bad $TRIPEDAL_COMPILE is bad input (exit 2), not a traceback from deep inside a job."""
    from stability.compiled import resolve_policy

    try:
        resolve_policy()
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tripedal",
        description="Poincaré stability of hybrid legged-robot models: periodic orbits, exact "
                    "Floquet multipliers (every Jacobian cross-checked), sweeps, paper figures.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def model_command(name, help_text):
        p = sub.add_parser(name, help=help_text, description=help_text, epilog=EPILOG,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        p.add_argument("model", metavar="MODEL", help="hopper, slip, monopod or minitaur")
        p.add_argument("--set", action="append", metavar="NAME=VALUE",
                       help="set a parameter (repeatable); `tripedal parameters MODEL` lists them")
        p.add_argument("--gait", help="minitaur only: tripedal-vertical (default), tripedal-fore-aft, "
                                      "quadrupedal-fore-aft, or a gait file")
        p.add_argument("--calibration", choices=("voltage", "template"),
                       help=f"minitaur only: how u_j becomes a leg force (default {DEFAULT_CALIBRATION})")
        p.add_argument("--missing-leg", metavar="LEG", help="minitaur only: LF, LB, RF, RB or none")
        return p

    p = model_command("fixed-point", "find the periodic orbit (fixed point of the apex return map) and its multipliers")
    p.add_argument("--all", action="store_true", help="find every fixed point over the model's search range")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--from-gait", metavar="GAIT",
                   help="minitaur only: reach the orbit from GAIT's settled orbit by homotopy in the parameters "
                        "(for a gait whose pronk does not settle from its start pose; same missing leg)")
    p.set_defaults(func=cmd_fixed_point)

    p = model_command("sweep", "fixed points and spectra over a 1-D or 2-D parameter grid (resumable)")
    p.add_argument("--vary", action="append", required=True, metavar="NAME=START:STOP:COUNT",
                   help="a swept parameter; START and STOP included (like numpy.linspace); repeat for 2-D")
    p.add_argument("--out", required=True, metavar="DIR", help="results.csv, spectra and metadata.json go here")
    p.add_argument("--workers", type=int, default=None, help="processes (default: min(2, cores))")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run on this dask.distributed cluster instead (pip install tripedal[dask])")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)

    p = model_command("continuation", "follow the orbit in one parameter; report folds, period doublings, "
                                      "Neimark-Sacker and sequence changes")
    p.add_argument("--parameter", required=True, metavar="NAME", help="the continued parameter")
    p.add_argument("--to", required=True, type=float, metavar="VALUE", help="where to stop (from its --set value)")
    p.add_argument("--step", type=float, help="initial step (default: robot 0.25 in the parameter; templates a "
                                              "tenth of the range in arclength)")
    p.add_argument("--method", choices=("arclength", "natural"),
                   help="default arclength (templates), natural (robot)")
    p.add_argument("--out", metavar="FILE", help="also write the JSON result here")
    p.add_argument("--json", action="store_true", help="print the JSON result on stdout")
    p.set_defaults(func=cmd_continuation)

    p = sub.add_parser("anchor", help="the anchoring test: does the robot's pronk anchor the AD template?",
                       description="Robot orbits over k_st vs the AD template at matched parameters: apex slopes, "
                                   "spectra, projected limit cycles, trunk tilt, a verdict per gain; writes "
                                   "DIR/anchor.json and DIR/anchor.png/.pdf (the robot orbits are resumable).")
    p.add_argument("--gait", default="tripedal-vertical",
                   help="tripedal-vertical (default), tripedal-fore-aft, quadrupedal-fore-aft, or a gait file")
    p.add_argument("--kst", default="5.5:7.5:5", metavar="START:STOP:COUNT",
                   help="the gains (default 5.5:7.5:5, the paper's vertical range)")
    p.add_argument("--calibration", choices=("both", "voltage", "template"), default="both",
                   help="force calibration(s) (default both)")
    p.add_argument("--out", default="anchor", metavar="DIR", help="results go here (default ./anchor)")
    p.add_argument("--workers", type=int, default=1, help="processes for the robot orbits (default 1)")
    p.add_argument("--json", action="store_true", help="print the whole result as JSON on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_anchor)

    p = sub.add_parser("cot", help="cost of transport of fore-aft pronking, four legs vs three, over the AD gain",
                       description="Specific resistance sigma = P/(mu_r g v) of the quadrupedal and tripedal "
                                   "fore-aft orbits over k_st: the paper's appendix estimate and the physical "
                                   "figure (sum of mean(I^2) R + positive work); the claim's cost and speed ratios.")
    p.add_argument("--kst", default="5.5:7.5:3", metavar="START:STOP:COUNT", help="the gains (default 5.5:7.5:3)")
    p.add_argument("--calibration", choices=("voltage", "template"), default="voltage")
    p.add_argument("--out", default="cot", metavar="DIR", help="results go here (default ./cot)")
    p.add_argument("--workers", type=int, default=1, help="processes for the robot orbits (default 1)")
    p.add_argument("--json", action="store_true", help="print the whole result as JSON on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_cot)

    p = model_command("simulate", "event-driven simulation from the model's starting state")
    p.add_argument("--hops", type=int, default=10, help="number of apexes to simulate (default 10)")
    p.add_argument("--out", metavar="DIR", help="write trajectory.csv and plots here")
    p.add_argument("--json", action="store_true", help="print per-hop results as JSON on stdout")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("figures", help="regenerate the paper's figures (PNG and PDF)")
    p.add_argument("--out", default="figures", metavar="DIR", help="output folder (default ./figures)")
    p.add_argument("--only", nargs="+", metavar="NAME", help="only these figures")
    p.add_argument("--robot-data", metavar="DIR",
                   help="stored robot studies to draw the robot figures from (default: the shipped "
                        "paper_figures/stored; make one with `python -m paper_figures.robot_data --out DIR`)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_figures)

    p = sub.add_parser("info", help="the robot model: mass, resting height, leg geometry, static margins")
    p.add_argument("model", metavar="MODEL", help="minitaur")
    p.add_argument("--gait", default="tripedal-vertical",
                   help="tripedal-vertical, tripedal-fore-aft, quadrupedal-fore-aft, or a gait file path")
    p.add_argument("--missing-leg", metavar="LEG", help="LF, LB, RF, RB or none (default: the gait's)")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("parameters", help="list a model's parameters with units and defaults")
    p.add_argument("model", metavar="MODEL")
    p.add_argument("--gait", help="minitaur only")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_parameters)

    p = sub.add_parser("cache", help="the cache of compiled CasADi functions: info or clear",
                       description="Compiled functions are cached in $TRIPEDAL_CACHE_DIR (default "
                                   "$XDG_CACHE_HOME/tripedal or ~/.cache/tripedal); $TRIPEDAL_COMPILE=0 turns "
                                   "compiling off.")
    p.add_argument("action", choices=("info", "clear"))
    p.add_argument("--json", action="store_true", help="info: print one JSON object on stdout")
    p.set_defaults(func=cmd_cache)

    p = sub.add_parser("bench", help="rerun the benchmarks and print the ratios (see BENCHMARKS.md)",
                       description="Templates vs SciPy + finite differences, compiled vs CasADi's VM (hopper, "
                                   "robot), the robot's map + Jacobian vs SciPy + Pinocchio + finite differences, "
                                   "and the sweep scaling table, with the machine load.")
    p.add_argument("--quick", action="store_true",
                   help="fewer repeats, no robot map + Jacobian (minutes), the scaling benchmark's small grid")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(func=cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    from robots.model import ParameterError
    from stability import NoFixedPoint, SimulationError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        _check_compile_environment()
        return args.func(args)
    except (ParameterError, UsageError) as exc:
        print(f"tripedal: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except NoFixedPoint as exc:
        print(f"tripedal: no periodic orbit: {exc}", file=sys.stderr)
        return EXIT_NO_ORBIT
    except SimulationError as exc:
        print(f"tripedal: simulation failed: {exc}", file=sys.stderr)
        return EXIT_NO_ORBIT
    except KeyboardInterrupt:
        print("tripedal: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
