"""``tripedal``: the command line, a thin layer over the Python API: parse, run the job, format.

Exit codes: 0 success; 2 bad input (unknown model, option or parameter, a value that is NaN or
out of range, a malformed --vary), one line naming it; 3 no periodic orbit or a failed study
(Newton failed, none exists at these parameters, the robot fell), with the reason; 1 an internal
error, one line (the traceback only with ``--debug``). JSON goes to stdout; messages and errors
go to stderr.
"""
from __future__ import annotations

import argparse
import sys
import traceback
from pathlib import Path

from robots.model import ParameterError, coerce
from robots.registry import MODELS, all_options, get_model, model_options
from stability import NoFixedPoint, SimulationError, StartNotEvaluable

EXIT_INTERNAL = 1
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
  tripedal fixed-point minitaur       (rigid Coulomb ground, the default: no period-1 orbit at mu 0.8, exit 3;
                                       the message names the settling run's period-3 pattern)
  tripedal fixed-point minitaur --set friction=1.0 --returns 2   (a stable period-2 pronk)
  tripedal fixed-point minitaur --contact pinned --set kst=6.5 --json     (the paper's rigid model)
  tripedal fixed-point minitaur --contact compliant --set stance_compression=0.0065 --returns 3
  tripedal fixed-point minitaur --set friction=3   (stable period-1 pronk on the rigid Coulomb ground, S = 3 mm)
  tripedal simulate minitaur --gait tripedal-vertical --set friction=1.5 --hops 10 --out out/robot
  tripedal anchor --gait tripedal-vertical --contact pinned --vary kst=5.5:7.5:5 --out out/anchor
  tripedal continuation hopper --set kt=2 --set c=11.9 --parameter kt --to 7.5
  tripedal export minitaur --format mjcf --out out/minitaur.xml
  tripedal crosscheck minitaur --gait tripedal-vertical --engine mujoco --hops 20
  tripedal robustness minitaur --contact pinned --out out/robustness     (largest perturbation survived)
  tripedal optimize hopper --set kt=5 --set c=11.9 --free kt --max-spectral-radius 0.75 --out out/opt
  tripedal cache info               (compiled and built functions: where, how many, which compiler)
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


def _study_ground(args, gait, calibration) -> tuple[str | None, dict]:
    """(contact, fixed parameters) of a robot study (anchor, cot), checked: a bad gait, --contact
    or --set value is exit 2 before any orbit. kst is the study's varied gain, never fixed."""
    fixed = parse_sets(args.set)
    if "kst" in fixed:
        raise UsageError(f"--set kst={fixed['kst']}: this study varies kst (--vary kst=START:STOP:COUNT)")
    from studies.jobs.robot_branch import branch_model

    branch_model(gait, calibration, args.contact).resolve(fixed)
    return args.contact, fixed


def _model_name(args) -> str:
    return getattr(args, "model", None) or "minitaur"


def _options(args, model: str | None = None) -> dict:
    """The build options given on the command line for ``model`` (options it does not take: exit 2)."""
    model = model or _model_name(args)
    declared = {o.name for o in model_options(model)}
    given = {name: getattr(args, name) for name in all_options() if getattr(args, name, None) is not None}
    wrong = [n for n in given if n not in declared]
    if wrong:
        options = all_options()
        raise UsageError("; ".join(f"{options[n][0].flag} applies to {', '.join(options[n][1])} only, not to {model!r}"
                                   for n in wrong))
    return given


def _model(args, **overrides):
    return get_model(_model_name(args), **{**_options(args), **overrides})


def _print_json(obj) -> None:
    from studies.store import json_text

    sys.stdout.write(json_text(obj, indent=2))


def _gains(args):
    """--vary kst=START:STOP:COUNT of the robot studies (anchor, cot), and --workers, checked."""
    from studies.jobs.sweep import parse_vary

    try:
        name, values = parse_vary(args.vary)
    except ValueError as exc:
        raise UsageError(f"--vary {args.vary!r}: {exc}") from None
    if name != "kst":
        raise UsageError(f"--vary {args.vary!r}: this study varies the AD gain kst only")
    if args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    return values


def _with_settling(model, returns: int):
    """``model`` whose fixed-point search starts Newton from the last of ``returns`` returns to
    the section simulated from its start (0: from its initial guess), in place of its policy's."""
    import dataclasses

    what = (f"settling {returns} returns from the start, then Newton with the exact Jacobian and the cross-checks"
            if returns else "Newton from the model's initial guess")
    return dataclasses.replace(model, solve=dataclasses.replace(model.solve, settle_returns=returns,
                                                                description=what))


def cmd_fixed_point(args) -> int:
    from studies.jobs.homotopy import check_same_system, reach_by_homotopy, staged_homotopy
    from studies.jobs.orbit import find_all_orbits, find_orbit, format_orbit, orbit_report

    model = _model(args)
    params = model.resolve(parse_sets(args.set))
    if args.staged and not args.from_gait:
        raise UsageError("--staged needs --from-gait GAIT")
    if args.returns < 1:
        raise UsageError(f"--returns must be >= 1, got {args.returns}")
    if args.returns != 1 and (args.all or args.from_gait):
        raise UsageError("--returns K > 1 goes with the plain search only (not --all or --from-gait)")
    if args.settle is not None:
        if args.settle < 0:
            raise UsageError(f"--settle must be >= 0 returns, got {args.settle}")
        if args.all or args.from_gait:
            raise UsageError("--settle N goes with the plain search only (not --all or --from-gait)")
        model = _with_settling(model, args.settle)
    if args.from_gait:
        if args.all:
            raise UsageError("--all and --from-gait: give one")
        if "gait" not in {o.name for o in model_options(model.name)}:
            raise UsageError(f"--from-gait: the model {model.name!r} has no gaits")
        source = _model(args, gait=args.from_gait)
        try:
            check_same_system(model, source, f"gait {args.from_gait!r}")
        except ValueError as exc:
            raise UsageError(f"--from-gait {args.from_gait!r}: {exc}") from None
        print(f"tripedal: {model.name}: the {args.from_gait} orbit, carried to the target gait by homotopy, then "
              f"the cross-checks (several minutes)", file=sys.stderr)
        try:
            if args.staged:
                record = staged_homotopy(model, params, source, source.resolve(parse_sets(args.set)),
                                         [("controller constants and rest lengths",
                                           [n for n in model.parameter_names if "angle" not in n
                                            or n.startswith("angle_")])])
                if not record["reached"]:
                    raise NoFixedPoint(f"staged homotopy stalled in stage {record['stalled_at']!r}: "
                                       f"{record['stages'][-1].get('stalled', '')[:300]}")
                fp, path = record.pop("orbit"), record
            else:
                fp, path = reach_by_homotopy(model, params, source, source.resolve(parse_sets(args.set)),
                                             source_label=args.from_gait)
        except ValueError as exc:
            raise UsageError(f"--from-gait {args.from_gait!r}: {exc}") from None
        report = orbit_report(model, params, fp)
        report["homotopy"] = path
    elif args.all:
        found = find_all_orbits(model, params)
        reports = [orbit_report(model, params, fp) for fp in found]
        if args.json:
            _print_json({"fixed_points": reports})
        else:
            for r in reports:
                print(format_orbit(r))
        if not found:
            print(f"tripedal: {model.name}: no fixed point found in "
                  f"{model.search_range(params) if model.search_range else 'no search range'}", file=sys.stderr)
            return EXIT_NO_ORBIT
        return 0
    else:
        print(f"tripedal: {model.name}: {model.solve.description}", file=sys.stderr)
        report = orbit_report(model, params, find_orbit(model, params, returns=args.returns))
    if args.json:
        _print_json(report)
    else:
        print(format_orbit(report))
    return 0


def cmd_sweep(args) -> int:
    from stability.sweep_dask import check_address
    from studies.jobs.sweep import SweepMismatch, parse_vary, run_sweep

    try:
        varies = [parse_vary(v) for v in args.vary]
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    fixed = parse_sets(args.set)
    model = _model(args)
    for name, _ in varies:
        model.parameter(name)
    model.resolve({**fixed, **{name: values[0] for name, values in varies}})
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    if args.scheduler is not None:
        if args.workers is not None:
            raise UsageError(f"--workers {args.workers} and --scheduler {args.scheduler}: give one "
                             f"(on a scheduler the cluster's workers run the sweep)")
        try:
            check_address(args.scheduler, label="--scheduler")
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    try:
        summary = run_sweep(model.name, varies, fixed, args.out, workers=args.workers, progress=not args.quiet,
                            command=" ".join(["tripedal", *sys.argv[1:]]), model_options=_options(args),
                            scheduler=args.scheduler)
    except (SweepMismatch, ConnectionError, ModuleNotFoundError) as exc:   # ...or no dask / no scheduler
        raise UsageError(str(exc)) from None
    print(f"tripedal: sweep done: {summary.get('converged', '?')} converged, {summary.get('failed', '?')} failed, "
          f"{summary.get('reused', 0)} reused from a previous run -> {args.out}", file=sys.stderr)
    return 0


def cmd_anchor(args) -> int:
    from paper_figures.anchor import draw_anchor
    from studies.jobs.anchor import anchor_study, format_anchor
    from studies.store import write_json

    kst = _gains(args)
    calibrations = ("voltage", "template") if args.calibration == "both" else (args.calibration,)
    contact, fixed = _study_ground(args, args.gait, calibrations[0])   # bad input: exit 2 before any orbit
    print(f"tripedal: anchor: robot orbits at {len(kst)} gains x {len(calibrations)} calibration(s) on the "
          f"{contact or 'default'} ground (minutes each; resumable in {args.out})", file=sys.stderr)
    result = anchor_study(args.gait, kst, args.out, calibrations, workers=args.workers, progress=not args.quiet,
                          contact=contact, fixed=fixed)
    out = Path(args.out)
    write_json(out / "anchor.json", result)
    files = draw_anchor(result, out / "anchor")
    if args.json:
        _print_json(result)
    else:
        print(format_anchor(result))
    print(f"tripedal: anchor: {out / 'anchor.json'}, {', '.join(str(f) for f in files)}", file=sys.stderr)
    return 0


def cmd_continuation(args) -> int:
    from studies.jobs.continuation import format_continuation, run_continuation

    model = _model(args)
    model.resolve(parse_sets(args.set))
    model.parameter(args.parameter)
    if args.step is not None and not args.step > 0:
        raise UsageError(f"--step must be > 0, got {args.step}")
    try:
        result = run_continuation(model.name, args.parameter, args.to, parse_sets(args.set),
                                  model_options=_options(args), step=args.step, method=args.method,
                                  across=args.across, out=args.out,
                                  progress=lambda line: print(line, file=sys.stderr, flush=True))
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
    from studies.jobs.cot import GAITS, cot_study, format_cot
    from studies.store import write_json

    kst = _gains(args)
    contact, fixed = _study_ground(args, GAITS[0], args.calibration)
    print(f"tripedal: cot: robot orbits of 2 fore-aft gaits at {len(kst)} gains on the {contact or 'default'} "
          f"ground (minutes each; resumable in {args.out})", file=sys.stderr)
    result = cot_study(kst, args.out, args.calibration, workers=args.workers, progress=not args.quiet,
                       contact=contact, fixed=fixed)
    path = write_json(Path(args.out) / "cot.json", result)
    print(f"tripedal: cot: {path}", file=sys.stderr)
    if args.json:
        _print_json(result)
    else:
        print(format_cot(result))
    return 0


def cmd_simulate(args) -> int:
    from studies.jobs.simulate import format_simulation, run_simulation

    model = _model(args)
    params = model.resolve(parse_sets(args.set))
    if args.hops < 1:
        raise UsageError(f"--hops must be >= 1, got {args.hops}")
    result = run_simulation(model, params, hops=args.hops, out_dir=args.out)
    if args.json:
        _print_json(result)
    else:
        print(format_simulation(result))
    if result.get("simulation_error"):   # a stall or a Zeno execution: the run so far is above
        print(f"tripedal: simulation failed: {result['stopped']}", file=sys.stderr)
        return EXIT_NO_ORBIT
    return 0


def cmd_robustness(args) -> int:
    from studies.jobs.robustness import check_options, format_robustness, run_robustness

    model = _model(args)
    params = model.resolve(parse_sets(args.set))
    max_sizes = {}
    for item in args.max or []:
        name, sep, value = item.partition("=")
        if not sep:
            raise UsageError(f"--max expects NAME=SIZE, got {item!r}")
        try:
            max_sizes[name.strip()] = float(value)
        except ValueError:
            raise UsageError(f"--max {item!r}: SIZE must be a number") from None
    try:   # bad names, sizes or counts: exit 2 before any orbit
        check_options(model, args.perturb, max_sizes, args.returns, args.tol, args.bisections)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    print(f"tripedal: {model.name}: the orbit ({model.solve.description}), then per perturbation and sign a "
          f"bisection of {args.returns}-return simulations", file=sys.stderr)
    result, files = run_robustness(model, params, args.out, names=args.perturb, max_sizes=max_sizes,
                                   returns=args.returns, tol=args.tol, bisections=args.bisections,
                                   progress=not args.quiet)
    if args.json:
        _print_json(result)
    else:
        print(format_robustness(result))
    print(f"tripedal: robustness: {', '.join(str(f) for f in files)}", file=sys.stderr)
    if not result["orbit"]["stable"]:
        return EXIT_NO_ORBIT
    return 0


def cmd_optimize(args) -> int:
    from studies.jobs import optimize as job

    try:   # a bad formulation: exit 2 before the model is built
        job.check_spectral_constraint(args.spectral_constraint)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    model = _model(args)
    params = model.resolve(parse_sets(args.set))
    try:   # bad names, values or counts: exit 2 before any orbit
        bounds = job.parse_bounds(args.bound)
        job.check_options(model, params, args.free, args.max_spectral_radius, args.objective, bounds,
                      args.state_weight, args.returns, args.max_iter, args.spectral_constraint, args.period)
        formulation = job.resolve_formulation(args.nlp, model.system.nx, args.spectral_constraint,
                                              args.second_derivatives)
        job.check_follow(args.follow_sequences, formulation)
        job.check_edge_margin(args.edge_margin, formulation)
        job.check_objective_nlp(args.objective, formulation)
        job.check_constraints(model, formulation, args.constraints, args.friction_margin, args.allow_slip,
                              args.speed_min, args.speed)
        if job.is_robot(model):   # the option values (margin, speeds) before any orbit
            from studies.analysis.orbit_constraints import robot_constraints

            robot_constraints(model, params, names=[], friction_margin=args.friction_margin,
                              speed_min=args.speed_min, speed=args.speed)
    except ValueError as exc:
        if isinstance(exc, ParameterError):
            raise
        raise UsageError(str(exc)) from None
    over = (f"{', '.join(args.free)} (the reduced NLP: Newton's orbit at each trial point)" if formulation == "reduced"
            else f"the section state and {', '.join(args.free)}")
    print(f"tripedal: {model.name}: the start orbit ({model.solve.description}), then IPOPT over {over} "
          f"(one line per iteration), then the checks", file=sys.stderr)
    log = None if args.quiet else (lambda line: print(f"tripedal: optimize: {line}", file=sys.stderr, flush=True))
    try:
        result, files = job.run_optimize(
            model, params, args.out, command=" ".join(["tripedal", *sys.argv[1:]]), free=args.free,
            rho_max=args.max_spectral_radius, objective=args.objective, bounds=bounds, state_weight=args.state_weight,
            returns=args.returns, max_iter=args.max_iter, spectral_constraint=args.spectral_constraint,
            second_derivatives=args.second_derivatives, formulation=args.nlp, follow_sequences=args.follow_sequences,
            constraints=args.constraints, friction_margin=args.friction_margin, allow_slip=args.allow_slip,
            speed_min=args.speed_min, speed=args.speed, edge_margin=args.edge_margin, period=args.period, log=log)
    except job.InadmissibleStart as exc:
        print(f"tripedal: optimize: the start orbit is not admissible: {exc}", file=sys.stderr)
        return EXIT_NO_ORBIT
    except StartNotEvaluable as exc:   # no orbit beside the start, so no gradient: IPOPT cannot begin
        print(f"tripedal: optimize: cannot start from this orbit: {exc}", file=sys.stderr)
        return EXIT_NO_ORBIT
    if args.json:
        _print_json(result)
    else:
        print(job.format_optimize(result))
    print(f"tripedal: optimize: {', '.join(str(f) for f in files)}", file=sys.stderr)
    ok, line = job.outcome(result)
    if not ok:
        print(f"tripedal: optimize: {line}", file=sys.stderr)
        return EXIT_NO_ORBIT
    return 0


def cmd_crosscheck(args) -> int:
    from studies.jobs.crosscheck import ENGINES, CrosscheckError, format_crosscheck, run_crosscheck

    if args.model != "minitaur":
        raise UsageError(f"crosscheck simulates the robot only: MODEL must be minitaur, got {args.model!r}")
    if args.engine not in ENGINES:
        raise UsageError(f"--engine {args.engine!r}: expected one of {', '.join(ENGINES)}")
    if args.hops < 1:
        raise UsageError(f"--hops must be >= 1, got {args.hops}")
    if args.timestep is not None and not args.timestep > 0:
        raise UsageError(f"--timestep must be > 0 s, got {args.timestep}")
    if args.solref is not None and not all(x > 0 for x in args.solref):
        raise UsageError(f"--solref T D: time constant T [s] and damping ratio D must be > 0, got {args.solref}")
    model = _model(args)
    params = model.resolve(parse_sets(args.set))
    settings = {k: v for k, v in (("timestep_s", args.timestep), ("solref", args.solref)) if v is not None}
    try:
        result = run_crosscheck(model, params, args.hops, engine=args.engine, **settings)
    except CrosscheckError as exc:
        raise UsageError(str(exc)) from None
    if args.json:
        _print_json(result)
    else:
        print(format_crosscheck(result))
    return 0


def cmd_figures(args) -> int:
    from studies.jobs.figures import generate

    try:
        paths = generate(Path(args.out), only=args.only or None, progress=not args.quiet, robot_data=args.robot_data)
    except (KeyError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    for p in paths:
        print(p)
    return 0


def cmd_info(args) -> int:
    from studies.jobs.info import format_info, robot_info

    if args.model != "minitaur":
        raise UsageError(f"info knows the robot only: MODEL must be minitaur, got {args.model!r} "
                         f"(for a template, try `tripedal parameters {args.model}`)")
    model = _model(args)      # checks the gait and the leg (exit 2)
    if args.which_leg is not None:
        from robots.minitaur.hybrid import check_com_offset
        from studies.jobs.info import format_which_leg, which_leg_table

        for x in args.which_leg:
            try:
                check_com_offset(x)
            except ValueError as exc:
                raise UsageError(f"--which-leg {x!r}: {exc}") from None
        rows = which_leg_table(model.options["gait"], args.which_leg)
        if args.json:
            _print_json({"gait": model.options["gait"], "rows": rows})
        else:
            print(format_which_leg(model.options["gait"], rows))
        return 0
    info = robot_info(model.options["gait"], model.options["missing_leg"], model.options.get("com_offset", 0.0))
    if args.json:
        _print_json(info)
    else:
        print(format_info(info))
    return 0


def cmd_parameters(args) -> int:
    model = _model(args)
    for name, value in parse_sets(args.set).items():     # values given are checked, though none is needed
        coerce(model.parameter(name), value)
    rows = [{"name": p.name, "unit": p.unit, "default": p.default, "description": p.description}
            for p in model.parameters]
    if args.json:
        _print_json(rows)
    else:
        for r in rows:
            default = "required" if r["default"] is None else f"{r['default']:g}"
            print(f"  {r['name']:<16s} {default:>10s} {r['unit']:<8s} {r['description']}")
    return 0


def cmd_export(args) -> int:
    from robots.minitaur.export import ExportError, write_export
    from robots.minitaur.hybrid import hybrid_of

    if args.model != "minitaur":
        raise UsageError(f"export writes the robot only: MODEL must be minitaur, got {args.model!r}")
    model = _model(args)
    h = hybrid_of(model)
    friction = float(model.resolve(parse_sets(args.set))["friction"])     # checked: exit 2 if bad
    options = {"friction": friction} if args.format == "mjcf" else {}
    try:
        path = write_export(args.format, args.out, h.params, h.gait.missing_leg, **options)
    except ExportError as exc:
        raise UsageError(str(exc)) from None
    print(f"tripedal: export: {args.format} of the minitaur (missing leg {h.gait.missing_leg}"
          + (f", friction {friction:g}" if options else "") + f") -> {path}", file=sys.stderr)
    return 0


def cmd_cache(args) -> int:
    from stability import compiled, function_cache

    if args.action == "clear":
        removed = compiled.clear_cache()
        functions = function_cache.clear()
        print(f"tripedal: removed {removed} compiled libraries and {functions} built functions from "
              f"{compiled.cache_dir()}")
        return 0
    info = compiled.cache_info()
    info["functions"] = function_cache.info()
    if args.json:
        _print_json(info)
        return 0
    compiler = (f"{info['compiler']} ({info['compiler_version']})" if info["compiler"]
                else "none found: every function runs in CasADi's virtual machine")
    print(f"directory  : {info['directory']}")
    print(f"entries    : {info['entries']}")
    print(f"size       : {info['bytes'] / 1e6:.2f} MB")
    fc = info["functions"]
    print(f"functions  : {fc['entries']} built functions, {fc['bytes'] / 1e6:.2f} MB in {fc['directory']}"
          + ("" if fc["enabled"] else f" (off: ${function_cache.FUNCTION_CACHE_ENV}=0)"))
    print(f"compiler   : {compiler}")
    print(f"policy     : {info['policy']} (${compiled.COMPILE_ENV}: 0 never, 1 always, auto = functions of at "
          f"least {compiled.AUTO_MIN_INSTRUCTIONS} instructions)")
    return 0


def cmd_bench(args) -> int:
    from studies.benchmarks.bench import format_report, run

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


def _add_model_options(p, for_models: str | None = None) -> None:
    """One flag per build option of any model (``--gait``, ``--calibration``, ``--missing-leg``),
    from the models' own declarations; ``for_models`` restricts to one model's options."""
    for name, (opt, models) in all_options().items():
        if for_models is not None and for_models not in models:
            continue
        p.add_argument(opt.flag, dest=name, metavar=name.upper(),
                       help=f"{', '.join(models)} only: {opt.description}")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="tripedal",
        description="Poincaré stability of hybrid legged-robot models: periodic orbits, exact "
                    "Floquet multipliers (every Jacobian cross-checked), sweeps, paper figures.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--debug", action="store_true", help="show the traceback of an internal error "
                                                              "(accepted anywhere on the line)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def model_command(name, help_text, models=", ".join(MODELS)):
        p = sub.add_parser(name, help=help_text, description=help_text, epilog=EPILOG,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        p.add_argument("model", metavar="MODEL", help=models)
        p.add_argument("--set", action="append", metavar="NAME=VALUE",
                       help="set a parameter (repeatable); `tripedal parameters MODEL` lists them")
        _add_model_options(p)
        return p

    p = model_command("fixed-point", "find the periodic orbit (fixed point of the apex return map) and its multipliers")
    p.add_argument("--all", action="store_true", help="find every fixed point over the model's search range")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--from-gait", metavar="GAIT",
                   help="reach the orbit from GAIT's orbit by homotopy in the parameters (for a gait whose "
                        "pronk does not settle from its start pose; same missing leg)")
    p.add_argument("--staged", action="store_true",
                   help="with --from-gait: move the controller constants and rest lengths first, the leg angles "
                        "last (says which group stops the path)")
    p.add_argument("--returns", type=int, default=1, metavar="K",
                   help="a period-K orbit: a fixed point of the K-th return map P^K (default 1)")
    p.add_argument("--settle", type=int, default=None, metavar="N",
                   help="start Newton from the last of N returns to the section simulated from the model's start "
                        "(default: the model's own, 20 for the robot, none for the templates)")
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
    p.add_argument("--step", type=float, help="initial step (default: the model's; robot 0.25 in the parameter, "
                                              "templates a tenth of the range in arclength)")
    p.add_argument("--method", choices=("arclength", "natural"),
                   help="default: the model's (templates arclength, robot natural)")
    p.add_argument("--across", type=int, default=0, metavar="K",
                   help="go on past up to K mode-sequence changes, along the sequence the flow takes there "
                        "(each switch reported with both one-sided spectra; default 0: stop at the first)")
    p.add_argument("--out", metavar="FILE", help="also write the JSON result here")
    p.add_argument("--json", action="store_true", help="print the JSON result on stdout")
    p.set_defaults(func=cmd_continuation)

    def robot_study(name, help_text, description, default_vary, calibrations, default_calibration):
        p = sub.add_parser(name, help=help_text, description=description)
        if name == "anchor":
            p.add_argument("--gait", default="tripedal-vertical",
                           help="tripedal-vertical (default), tripedal-fore-aft, quadrupedal-fore-aft, or a gait file")
        p.add_argument("--vary", default=default_vary, metavar="kst=START:STOP:COUNT",
                       help=f"the gains (default {default_vary})")
        p.add_argument("--set", action="append", metavar="NAME=VALUE",
                       help="hold a robot parameter at a value (repeatable; e.g. friction=1.5)")
        p.add_argument("--contact", choices={o.name: o for o in model_options("minitaur")}["contact"].choices,
                       help="the ground: coulomb (default), compliant or pinned (the idealisation), as in fixed-point")
        p.add_argument("--calibration", choices=calibrations, default=default_calibration,
                       help=f"force calibration(s) (default {default_calibration})")
        p.add_argument("--out", default=name, metavar="DIR", help=f"results go here (default ./{name})")
        p.add_argument("--workers", type=int, default=1, help="processes for the robot orbits (default 1)")
        p.add_argument("--json", action="store_true", help="print the whole result as JSON on stdout")
        p.add_argument("--quiet", action="store_true", help="no progress bar")
        return p

    robot_study("anchor", "the anchoring test: does the robot's pronk anchor the AD template?",
                "Robot orbits over k_st vs the AD template at matched parameters: apex slopes, spectra, projected "
                "limit cycles, trunk tilt, a verdict per gain; writes DIR/anchor.json and DIR/anchor.png/.pdf "
                "(the robot orbits are resumable).", "kst=5.5:7.5:5", ("both", "voltage", "template"),
                "both").set_defaults(func=cmd_anchor)
    robot_study("cot", "cost of transport of fore-aft pronking, four legs vs three, over the AD gain",
                "Specific resistance sigma = P/(mu_r g v) of the quadrupedal and tripedal fore-aft orbits over "
                "k_st: the paper's appendix estimate and the physical figure (sum of mean(I^2) R + positive "
                "work); the claim's cost and speed ratios.", "kst=5.5:7.5:3", ("voltage", "template"),
                "voltage").set_defaults(func=cmd_cot)

    p = model_command("simulate", "event-driven simulation from the model's starting state")
    p.add_argument("--hops", type=int, default=10, help="number of apexes to simulate (default 10)")
    p.add_argument("--out", metavar="DIR", help="write trajectory.csv and plots here")
    p.add_argument("--json", action="store_true", help="print per-hop results as JSON on stdout")
    p.set_defaults(func=cmd_simulate)

    p = model_command("robustness", "the largest perturbation of the orbit's apex state (and, for the robot, the "
                                    "largest horizontal push at apex) that it survives, both signs, by bisection")
    p.add_argument("--perturb", nargs="+", metavar="NAME",
                   help="only these perturbations (default all; the robot: apex_height roll pitch fore_aft_speed "
                        "impulse_fore_aft impulse_sideways; a template: its section coordinates)")
    p.add_argument("--max", action="append", metavar="NAME=SIZE", help="the largest size tried for NAME (repeatable)")
    p.add_argument("--returns", type=int, default=30, help="returns to the section a survivor makes (default 30)")
    p.add_argument("--tol", type=float, default=1e-3,
                   help="the last return within this of the orbit in the perturbed coordinates (default 1e-3)")
    p.add_argument("--bisections", type=int, default=6, help="bisection steps per perturbation and sign (default 6)")
    p.add_argument("--out", default="robustness", metavar="DIR", help="robustness.json and .png/.pdf (default ./robustness)")
    p.add_argument("--json", action="store_true", help="print the whole result as JSON on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_robustness)

    p = model_command("optimize", "the nearest gait (section state and --free parameters) whose Poincaré map has "
                                  "spectral radius <= --max-spectral-radius, by IPOPT")
    p.add_argument("--free", nargs="+", required=True, metavar="NAME", help="the parameters to optimise")
    p.add_argument("--objective", default="distance",
                   help="distance (default: the nearest gait in relative changes of the free parameters and the "
                        "section state), or one the model offers")
    p.add_argument("--max-spectral-radius", type=float, default=0.8, metavar="RHO",
                   help="the largest allowed |multiplier| (default 0.8)")
    p.add_argument("--bound", action="append", metavar="NAME=LO:HI",
                   help="bounds of a free parameter, within what the model allows (repeatable; LO or HI may be empty)")
    p.add_argument("--spectral-constraint", default="auto", metavar="jury|stein|auto",
                   help="how the spectral radius is bounded: jury (Jury's conditions, 1 or 2 section coordinates), "
                        "stein (Stein's X > 0, any dimension, strict) or auto (default: jury up to 2, stein above)")
    p.add_argument("--second-derivatives", default="auto", choices=("exact", "fd", "auto"),
                   help="the map's second derivatives in the spectral constraint's gradient: exact (CasADi through "
                        "CVODES), fd (central differences of the variational route's exact Jacobians) or auto "
                        "(default: exact up to 8 states, fd above: the robot)")
    p.add_argument("--nlp", default="auto", choices=("full", "reduced", "auto"),
                   help="full (the section state and the free parameters, the fixed point an equality), reduced (the "
                        "free parameters only, each trial point's orbit by Newton along the held sequence) or auto "
                        "(default: full up to 8 states, reduced above: the robot)")
    p.add_argument("--follow-sequences", type=int, default=0, metavar="N",
                   help="reduced NLP: where a change of the mode sequence (a guard outside it about to fire, an event "
                        "about to graze) stops the solve, step past it, find the orbit there and solve again on the "
                        "new sequence, at most N times; each switch is reported (default 0: hold the start's sequence)")
    p.add_argument("--edge-margin", type=float, default=0.0, metavar="M",
                   help="reduced NLP: keep each sequence-edge constraint (segment duration, event transversality, "
                        "an unfired guard) at least M of its start value, so the optimum is not a grazing orbit "
                        "(default 0)")
    p.add_argument("--constraints", nargs="+", default=None, metavar="NAME",
                   help="the robot's contact and hardware constraints, numbers of a sampled period (reduced NLP): "
                        "normal_force, normal_impulse (the pinned ground only: the one-sided grounds enforce them), friction, reach, "
                        "current, static_margin (default: all that apply), or "
                        "none")
    p.add_argument("--friction-margin", type=float, default=0.1, metavar="M",
                   help="robot: sticking toes use at most 1 - M of the friction cone (default 0.1)")
    p.add_argument("--allow-slip", action="store_true",
                   help="robot: allow a mode sequence in which a toe slides (default: refused)")
    speed = p.add_mutually_exclusive_group()
    speed.add_argument("--speed-min", type=float, default=None, metavar="V",
                       help="robot: the fore-aft speed at least V m/s")
    speed.add_argument("--speed", type=float, default=None, metavar="V", help="robot: the fore-aft speed V m/s")
    p.add_argument("--state-weight", type=float, default=1.0,
                   help="distance: the weight of the section state's relative change (default 1)")
    p.add_argument("--returns", type=int, default=60,
                   help="returns simulated from the start's section point at the optimum: at least this many, more "
                        "where the orbit's rate needs them to reach 1e-6 (default 60)")
    p.add_argument("--period", type=int, default=1, metavar="K",
                   help="a period-K orbit: a fixed point of the K-th return map P^K, found as fixed-point --returns K "
                        "finds it; the spectral radius is P^K's (default 1)")
    p.add_argument("--max-iter", type=int, default=100, help="IPOPT iterations at most (default 100)")
    p.add_argument("--out", default="optimize", metavar="DIR", help="report.md and result.json (default ./optimize)")
    p.add_argument("--json", action="store_true", help="print the whole result as JSON on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=cmd_optimize)

    p = model_command("crosscheck", "hop the robot in tripedal and in an independent engine (MuJoCo), compare "
                                    "hop by hop", "minitaur")
    p.add_argument("--engine", default="mujoco", help="the other simulator: mujoco (default; pip install -e '.[mujoco]')")
    p.add_argument("--hops", type=int, default=10, help="number of apexes to simulate (default 10)")
    p.add_argument("--timestep", type=float, metavar="S", help="MuJoCo timestep in s (default 0.0005)")
    p.add_argument("--solref", type=float, nargs=2, metavar=("T", "D"),
                   help="MuJoCo contact time constant T [s] and damping ratio D (default 0.001 1)")
    p.add_argument("--json", action="store_true", help="print the comparison as JSON on stdout")
    p.set_defaults(func=cmd_crosscheck)

    p = sub.add_parser("figures", help="regenerate the paper's figures (PNG and PDF)")
    p.add_argument("--out", default="figures", metavar="DIR", help="output folder (default ./figures)")
    p.add_argument("--only", nargs="+", metavar="NAME", help="only these figures")
    p.add_argument("--robot-data", metavar="DIR",
                   help="stored robot studies to draw the robot figures from (default: the shipped "
                        "paper_figures/stored; make one with `python -m studies.jobs.paper_data --out DIR`)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_figures)

    p = model_command("info", "the robot model: mass, resting height, leg geometry, static margins", "minitaur")
    p.add_argument("--json", action="store_true")
    p.add_argument("--which-leg", type=float, nargs="+", default=None, metavar="OFFSET",
                   help="instead: the gait mirrored to each of the four missing legs, its poses' static margins at "
                        "each CoM offset OFFSET (m, + forward; as --com-offset)")
    p.set_defaults(func=cmd_info)

    p = model_command("parameters", "list a model's parameters with units and defaults")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_parameters)

    p = model_command("export", "write the robot as URDF or MJCF from its one parameter file", "minitaur")
    p.add_argument("--format", required=True, choices=("urdf", "mjcf"), help="urdf or mjcf")
    p.add_argument("--out", required=True, metavar="FILE", help="the file to write (atomically)")
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("cache", help="the cache of compiled and built CasADi functions: info or clear",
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
    """Run one command; every error ends here, as one line and an exit code (module docstring)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv                  # accepted anywhere on the line
    argv = [a for a in argv if a != "--debug"]
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:          # argparse's own usage errors exit 2 with its message
        return int(exc.code or 0)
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
    except ArithmeticError as exc:   # overflow at extreme but valid parameters
        print(f"tripedal: no periodic orbit: the numbers leave floating point range ({type(exc).__name__}: {exc})",
              file=sys.stderr)
        return EXIT_NO_ORBIT
    except KeyboardInterrupt:
        print("tripedal: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - an internal error: one line, the traceback on request
        if debug:
            traceback.print_exc()
        print(f"tripedal: internal error: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
              + ("" if debug else " (--debug shows the traceback)"), file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
