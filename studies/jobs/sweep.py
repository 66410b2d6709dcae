"""The sweep job: fixed points and full multiplier spectra over a parameter grid.

``tripedal sweep MODEL --vary NAME=START:STOP:COUNT [--vary ...] [--set NAME=VALUE ...] --out DIR``
(on local processes, ``--workers N``, or on a dask cluster, ``--scheduler tcp://HOST:PORT``)
runs :func:`run_sweep`, which writes into DIR

* ``results.csv`` - one tidy row per grid point: ``point`` (flat grid index,
  first axis fastest), ``i_<name>`` (index on each axis), the varied
  parameters, ``converged``, ``apex_height``, ``period``,
  ``max_abs_multiplier``, ``stable``, ``n_unstable``, ``section_<coord>``
  (the fixed point's section coordinates), ``start`` (warm/cold/cold-retry/warm-backward/worker-lost),
  ``flags`` (the model's true physical flags, ``;``-separated, e.g.
  ``unphysical``), ``jacobian_fd_max_rel_err`` (the exact Jacobian against
  central differences), ``error`` (the reason a point failed) and
  ``elapsed_s``.  Floats are written with 17 significant digits (exact);
* ``spectra.jsonl`` - one JSON object per point, keyed by ``point`` and
  ``index``: every multiplier (re, im, abs), segment durations, mode
  sequence, cross-checks, the model's diagnostics, notes;
* ``metadata.json`` - model, every parameter value, the varied axes,
  tolerances, versions, the command, and one entry per run.

Every point is written as it arrives: first its spectra line, then its CSV
row (write, flush, fsync each), so the CSV row is the commit mark of a
point.  Re-running the same command resumes: points with a complete row
are not recomputed (except ``worker-lost`` ones, never solved), a
half-written last line is dropped, and a directory
whose metadata disagrees with the command (another model, parameter value,
axis or tolerance) is refused with a message that names the difference.

Solving: along each line of the grid (see :mod:`stability.sweep`) the first
point and any point after a failure start cold with
:func:`studies.jobs.orbit.find_orbit` (the model's solve policy: for the
templates Newton from the guess, then a scan; for the robot its settled pronk); the others warm-start Newton from the previous converged point.  A
point where no orbit is found is recorded with its reason; the sweep goes
on, and the summary counts the failures.
"""
from __future__ import annotations

import csv
import io
import json
import math
import shlex
import sys
import time
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from robots.model import ParameterError
from robots.registry import get_model
from stability.continuation import events_between_points
from stability.floquet import Multiplier
from stability.poincare import DEFAULT_INTEGRATOR
from stability.simulate import ZERO_BAND
from stability.sweep import Grid, PointResult, default_workers, iter_sweep
from stability.sweep_dask import WORKER_LOST, check_address
from studies.jobs.orbit import find_orbit
from studies.store import append_line, complete_lines, json_safe, versions, write_text

FORMAT = "tripedal-sweep/1"
SIM_TOLERANCES = {"rtol": 1e-10, "atol": 1e-12, "method": "DOP853"}


class SweepMismatch(ValueError):
    """The output directory holds a sweep with other settings."""


# -- --vary ---------------------------------------------------------------------------------------

def parse_vary(text: str) -> tuple[str, np.ndarray]:
    """``NAME=START:STOP:COUNT`` -> (NAME, numpy.linspace(START, STOP, COUNT)), both ends included.

    Raises ValueError naming the bad text.  COUNT = 1 needs START = STOP.
    """
    raw = text
    form = "expected NAME=START:STOP:COUNT, e.g. kt=2:7.5:12"
    if not isinstance(text, str):
        raise ValueError(f"--vary {raw!r}: {form}")
    name, sep, spec = text.partition("=")
    name = name.strip()
    if not sep or not name:
        raise ValueError(f"--vary {raw!r}: {form}")
    parts = spec.split(":")
    if len(parts) != 3:
        raise ValueError(f"--vary {raw!r}: {form} (got {len(parts)} field(s) after '=')")
    try:
        start, stop = float(parts[0]), float(parts[1])
    except ValueError:
        raise ValueError(f"--vary {raw!r}: START and STOP must be numbers ({form})") from None
    if not (math.isfinite(start) and math.isfinite(stop)):
        raise ValueError(f"--vary {raw!r}: START and STOP must be finite")
    try:
        count = int(parts[2].strip())
    except ValueError:
        raise ValueError(f"--vary {raw!r}: COUNT must be a whole number ({form})") from None
    if count < 1:
        raise ValueError(f"--vary {raw!r}: COUNT must be >= 1, got {count}")
    if count == 1 and start != stop:
        raise ValueError(f"--vary {raw!r}: COUNT = 1 with START != STOP is ambiguous; "
                         f"use --set {name}=VALUE or COUNT >= 2")
    return name, np.linspace(start, stop, count)


def _vary_text(name: str, values: np.ndarray) -> str:
    v = np.asarray(values, float)
    if v.size >= 1 and np.array_equal(v, np.linspace(v[0], v[-1], v.size)):
        return f"{name}={v[0]!r}:{v[-1]!r}:{v.size}"
    return f"{name}=[{','.join(repr(float(x)) for x in v)}]"


# -- the per-point solver (picklable: a model *name*, built in each process) -----------------------

class OrbitSolver:
    """``solve(values, previous) -> record`` for :func:`stability.sweep.iter_sweep`."""

    def __init__(self, model_name: str, fixed: Mapping[str, float], check: bool = True,
                 model_options: Mapping[str, object] | None = None):
        self.model_name, self.fixed = model_name, dict(fixed)
        self.check = check
        self.model_options = dict(model_options or {})

    def __call__(self, values: Mapping[str, float], previous: dict | None) -> dict:
        model = get_model(self.model_name, **self.model_options)
        params = model.resolve({**self.fixed, **values})
        if previous is None:
            fp = find_orbit(model, params, check=self.check)
            how = f"cold: {model.solve.description}"
        else:
            fp = find_orbit(model, params, [previous["section"][n] for n in model.section.coordinate_names],
                            check=self.check)
            how = "newton from the previous point"
        diag = {}
        if model.diagnostics is not None and fp.orbit is not None:
            diag = json_safe(model.diagnostics(fp.orbit, params))
        flags = [k for k, v in diag.items() if v is True]
        return {
            "section": {k: float(v) for k, v in fp.section_dict.items()},
            "apex_height": float(model.apex_height(fp.z, params)),
            "period": fp.period,
            "durations": [float(d) for d in fp.durations],
            "multipliers": [m.as_dict() for m in fp.multipliers],
            "max_abs_multiplier": fp.max_abs_multiplier,
            "stable": bool(fp.stable),
            "mode_sequence": str(fp.sequence),
            "checks": json_safe(fp.checks),
            "diagnostics": diag,
            "flags": flags,
            "notes": list(fp.notes),
            "solved_by": how,
        }


def multipliers_of(record: Mapping) -> list[Multiplier]:
    return [Multiplier(complex(m["re"], m["im"]), bool(m.get("impact_zero", False)))
            for m in record.get("multipliers", [])]


# -- files ----------------------------------------------------------------------------------------

def _columns(names: Sequence[str], coords: Sequence[str], shape_len: int) -> list[str]:
    idx = [f"i_{n}" for n in names] if shape_len > 1 else []
    return (["point"] + idx + list(names) +
            ["converged", "apex_height", "period", "max_abs_multiplier", "stable", "n_unstable"] +
            [f"section_{c}" for c in coords] +
            ["start", "flags", "jacobian_fd_max_rel_err", "error", "elapsed_s"])


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ""
    return str(v)


def _one_line(text: str | None) -> str:
    return "" if text is None else " | ".join(s.strip() for s in str(text).splitlines() if s.strip())


def _row(res: PointResult, names, coords, shape_len) -> list[str]:
    r = res.record or {}
    mults = multipliers_of(r)
    checks = r.get("checks") or {}
    row = [str(res.point)] + ([str(i) for i in res.index] if shape_len > 1 else [])
    row += [_fmt(float(res.values[n])) for n in names]
    row += [_fmt(res.converged), _fmt(r.get("apex_height")), _fmt(r.get("period")),
            _fmt(r.get("max_abs_multiplier")), _fmt(r.get("stable")),
            _fmt(sum(1 for m in mults if m.modulus > 1.0)) if res.converged else ""]
    row += [_fmt((r.get("section") or {}).get(c)) for c in coords]
    row += [res.start, ";".join(r.get("flags", [])), _fmt(checks.get("jacobian_fd_max_rel_err")),
            _one_line(res.error), _fmt(round(res.elapsed, 6))]
    return row


def _csv_line(row: list[str]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(row)
    return buf.getvalue()


def _spectra_line(res: PointResult) -> str:
    r = res.record or {}
    obj = {"point": res.point, "index": list(res.index), "values": res.values, "converged": res.converged,
           "start": res.start, "line": res.line, "error": res.error, "notes": res.notes}
    for key in ("section", "multipliers", "durations", "mode_sequence", "apex_height", "period",
                "max_abs_multiplier", "stable", "checks", "diagnostics", "flags", "solved_by"):
        if key in r:
            obj[key] = r[key]
    if r.get("notes"):
        obj["notes"] = list(res.notes) + list(r["notes"])
    return json.dumps(json_safe(obj), allow_nan=False) + "\n"


def _load_existing(out: Path, grid: Grid, columns: list[str], names, coords) -> tuple[dict, dict]:
    """The done points (index -> PointResult) from results.csv + spectra.jsonl, and a repair report."""
    csv_path, spec_path = out / "results.csv", out / "spectra.jsonl"
    report = {"dropped_half_lines": 0, "dropped_bad_rows": 0, "dropped_orphan_spectra": 0, "retried_worker_lost": 0}
    spec_lines, d = complete_lines(spec_path)
    report["dropped_half_lines"] += d
    spectra: dict[int, dict] = {}     # what resuming needs of each spectra line (the rest stays on disk)
    for ln in spec_lines:
        if not ln.strip():
            continue
        try:
            obj = json.loads(ln)
            spectra.setdefault(int(obj["point"]), {k: obj[k] for k in LIGHT_RECORD + ("error", "start", "line")
                                                   if k in obj})
        except (ValueError, KeyError, TypeError):
            report["dropped_bad_rows"] += 1
    csv_lines, d = complete_lines(csv_path)
    report["dropped_half_lines"] += d
    done: dict[tuple, PointResult] = {}
    kept_rows: list[str] = []
    if csv_lines:
        header = next(csv.reader([csv_lines[0]]))
        if header != columns:
            raise SweepMismatch(f"{csv_path}: its columns {header} are not this sweep's {columns}; "
                                f"use another --out directory")
        for ln in csv_lines[1:]:
            if not ln.strip():
                continue
            try:
                row = next(csv.reader([ln]))
                if len(row) != len(columns):
                    raise ValueError("wrong field count")
                rec = dict(zip(columns, row))
                point = int(rec["point"])
                if not 0 <= point < grid.size:
                    raise ValueError("point out of range")
                index = grid.unflat(point)
                values = grid.values(index)
                if any(float(rec[n]) != values[n] for n in names):
                    raise ValueError("values do not match the grid")
                obj = spectra.get(point)
                if obj is None or index in done:
                    raise ValueError("no spectra line, or a duplicate")
            except (ValueError, KeyError, StopIteration):
                report["dropped_bad_rows"] += 1
                continue
            if rec["start"] == WORKER_LOST:          # never solved: its workers died; solve it now
                report["retried_worker_lost"] += 1
                continue
            converged = rec["converged"] == "true"
            record = None
            if converged:
                record = {k: obj[k] for k in LIGHT_RECORD if k in obj}
                # the seed of the next point: the exact section coordinates of the CSV row
                record["section"] = {c: float(rec[f"section_{c}"]) for c in coords}
            done[index] = PointResult(index, point, values, converged, record, obj.get("error"),
                                      obj.get("start", rec["start"]), int(obj.get("line", -1)),
                                      [], float(rec["elapsed_s"] or 0.0))
            kept_rows.append(ln)
    kept_points = {r.point for r in done.values()}
    uniq, seen, valid = [], set(), 0
    for ln in spec_lines:
        try:
            p = int(json.loads(ln)["point"])
        except (ValueError, KeyError, TypeError):
            continue
        valid += 1
        if p in kept_points and p not in seen:
            seen.add(p)
            uniq.append(ln)
    report["dropped_orphan_spectra"] = valid - len(uniq) - report["retried_worker_lost"]
    # rewrite both files with exactly the committed points, each once
    write_text(csv_path, _csv_line(columns) + "".join(ln + "\n" for ln in kept_rows))
    write_text(spec_path, "".join(ln + "\n" for ln in uniq))
    return done, report


#: What a sweep keeps of a point's record once it is written: the seed of the next point of its line
#: (``section``, all that :class:`OrbitSolver` reads of ``previous``) and what the summary and
#: :func:`sweep_events` read; the rest is on disk.  So memory grows by a few hundred bytes a point.
LIGHT_RECORD = ("section", "multipliers", "flags", "stable")


def _light(res: PointResult) -> PointResult:
    record = None if res.record is None else {k: res.record[k] for k in LIGHT_RECORD if k in res.record}
    return PointResult(res.index, res.point, res.values, res.converged, record, res.error, res.start, res.line,
                       [], res.elapsed)


def _signature(meta: dict) -> dict:
    return {k: meta.get(k) for k in ("format", "model", "model_options", "parameters", "varied", "tolerances",
                                     "line_length", "check")}


def _differences(old, new, prefix="") -> list[str]:
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for k in sorted(set(old) | set(new)):
            out += _differences(old.get(k), new.get(k), f"{prefix}.{k}" if prefix else str(k))
        return out
    if old != new:
        return [f"{prefix}: {json.dumps(old)[:120]} in the directory vs {json.dumps(new)[:120]} now"]
    return []


# -- the job --------------------------------------------------------------------------------------

def run_sweep(model_name: str, varies: Sequence[tuple[str, Sequence[float]]], fixed: Mapping[str, object] | None,
              out_dir, workers: int | None = None, progress: bool = True, *, command: str | None = None,
              line_length: int | None | str = "default", check: bool = True,
              retry_cold: bool = True, model_options: Mapping[str, object] | None = None,
              scheduler: str | None = None) -> dict:
    """Sweep ``model_name`` over the product grid of ``varies`` [(name, values), ...] at ``fixed``.

    Writes DIR/results.csv, DIR/spectra.jsonl, DIR/metadata.json (see the
    module docstring) and returns a summary dict: ``points``, ``computed``
    (this run), ``reused`` (from a previous run), ``converged``, ``failed``,
    ``stable``, ``failures`` (point, values, error; the first 20),
    ``events`` (stability changes and existence boundaries between
    neighbours along the first axis), ``elapsed_s``, ``points_per_s``,
    ``computed_points`` and the file paths.  ``scheduler`` (``tcp://HOST:PORT``)
    runs the lines on that dask.distributed cluster instead of ``workers``
    local processes.  Raises ValueError (or ParameterError) for bad input,
    SweepMismatch for a directory holding another sweep.
    """
    t_start = time.perf_counter()
    model_options = dict(model_options or {})
    model = get_model(model_name, **model_options)
    fixed = dict(fixed or {})
    varies = [(str(n), np.asarray(v, dtype=float).reshape(-1)) for n, v in varies]
    if not varies:
        raise ParameterError("a sweep needs at least one --vary NAME=START:STOP:COUNT")
    names = [n for n, _ in varies]
    for n in names:
        model.parameter(n)                      # unknown name -> ParameterError naming it
        if names.count(n) > 1:
            raise ParameterError(f"--vary {n} given more than once")
        if n in fixed:
            raise ParameterError(f"parameter {n} is both varied (--vary) and fixed (--set {n}={fixed[n]})")
    first = {n: float(v[0]) for n, v in varies}
    base = model.resolve({**fixed, **first})    # checks every fixed value, names the bad one
    for n, values in varies:
        for v in values:
            try:
                model.resolve({**fixed, **first, n: float(v)})
            except ValueError as exc:
                raise type(exc)(f"--vary {_vary_text(n, values)}: {exc}") from None
    grid = Grid.from_axes(varies)
    coords = model.section.coordinate_names
    columns = _columns(names, coords, len(grid.shape))
    lines_len = grid.default_line_length() if line_length == "default" else line_length
    if scheduler is not None:
        if workers is not None:
            raise ParameterError(f"--workers {workers} and --scheduler {scheduler}: give one (the cluster's "
                             f"workers run a sweep on a scheduler)")
        scheduler = check_address(scheduler, label="--scheduler")
    else:
        workers = default_workers() if workers is None else int(workers)
        if workers < 1:
            raise ParameterError(f"--workers must be >= 1, got {workers}")
    fixed_params = {k: float(v) for k, v in base.items() if k not in names}
    meta = {
        "format": FORMAT,
        "model": model.name,
        # the model's effective options (the defaults included: which ground the study stands on)
        "model_options": {k: (None if v is None else str(v)) for k, v in {**model.options, **model_options}.items()},
        "parameters": fixed_params,
        "varied": [{"name": n, "start": float(v[0]), "stop": float(v[-1]), "count": int(v.size),
                    "values": [float(x) for x in v]} for n, v in varies],
        "tolerances": {"newton_tol": model.solve.newton_tol, "fd_step": model.solve.fd_step, "integrator": model.solve.integrator,
                       "integrator_options": dict(model.solve.integrator_options or DEFAULT_INTEGRATOR), "simulation": dict(SIM_TOLERANCES),
                       "zero_band": ZERO_BAND, "t_max_s": model.max_period},
        "line_length": lines_len,
        "check": bool(check),
    }
    parameter_units = {p.name: p.unit for p in model.parameters}
    if command is None:
        command = "tripedal sweep " + " ".join(
            [shlex.quote(model.name)] + [f"--vary {shlex.quote(_vary_text(n, v))}" for n, v in varies] +
            [f"--set {shlex.quote(f'{k}={v}')}" for k, v in fixed.items()] + [f"--out {shlex.quote(str(out_dir))}"])
    out = Path(out_dir)
    meta_path, csv_path, spec_path = out / "metadata.json", out / "results.csv", out / "spectra.jsonl"
    done: dict = {}
    repair = {}
    runs = []
    if meta_path.exists():
        try:
            old = json.loads(meta_path.read_text(encoding="utf-8"))
        except ValueError as exc:
            raise SweepMismatch(f"{meta_path} is not valid JSON ({exc}); cannot resume - use another --out") from None
        diffs = _differences(_signature(old), _signature(meta))
        if diffs:
            raise SweepMismatch(f"{out} holds a different sweep; refusing to resume ({'; '.join(diffs[:5])}). "
                                f"Use another --out directory, or delete {out} to start again")
        runs = list(old.get("runs", []))
        done, repair = _load_existing(out, grid, columns, names, coords)
    elif csv_path.exists() or spec_path.exists():
        raise SweepMismatch(f"{out} has sweep results but no metadata.json; refusing to mix runs - "
                            f"use another --out directory")
    out.mkdir(parents=True, exist_ok=True)
    run_info = {"started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "command": command, "versions": versions(),
                "workers": workers, "scheduler": scheduler, "reused": len(done)}
    meta.update({"parameter_units": parameter_units, "section_coordinates": coords, "versions": versions(),
                 "command": command, "grid_shape": list(grid.shape), "points": grid.size,
                 "files": {"results": "results.csv", "spectra": "spectra.jsonl"},
                 "status": "running", "runs": runs + [run_info]})
    write_text(meta_path, json.dumps(meta, indent=2) + "\n")
    if not csv_path.exists():
        write_text(csv_path, _csv_line(columns))
    if not spec_path.exists():
        write_text(spec_path, "")

    from tqdm import tqdm

    solver = OrbitSolver(model.name, fixed_params, check=check, model_options=model_options)
    computed: list[PointResult] = []     # what the summary needs of each point, not its whole record
    n_failed = 0
    bar = tqdm(total=grid.size, initial=len(done), desc=f"sweep {model.name}", unit="pt", file=sys.stderr,
               disable=not progress, dynamic_ncols=True)
    status = "incomplete"
    try:
        with open(spec_path, "a", encoding="utf-8", newline="") as fs, \
                open(csv_path, "a", encoding="utf-8", newline="") as fc:
            for res in iter_sweep(solver, grid, workers=workers, line_length=lines_len, done=done,
                                  retry_cold=retry_cold, scheduler=scheduler):
                append_line(fs, _spectra_line(res))
                append_line(fc, _csv_line(_row(res, names, coords, len(grid.shape))))
                computed.append(_light(res))
                bar.update(1)
                if not res.converged:
                    n_failed += 1
                    bar.set_postfix(failed=n_failed, refresh=False)
        status = "complete"
    finally:
        bar.close()
        elapsed = time.perf_counter() - t_start
        run_info.update({"finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "computed": len(computed),
                         "elapsed_s": elapsed, "status": status})
        meta["status"] = status
        write_text(meta_path, json.dumps(json_safe(meta), indent=2) + "\n")

    everything = {**{r.index: r for r in done.values()}, **{r.index: r for r in computed}}
    results = sorted(everything.values(), key=lambda r: r.point)
    failed = [r for r in results if not r.converged]
    solve_time = sum(r.elapsed for r in computed)
    summary = {
        "model": model.name,
        "out_dir": str(out),
        "results": str(csv_path),
        "spectra": str(spec_path),
        "metadata": str(meta_path),
        "points": grid.size,
        "computed": len(computed),
        "reused": len(done),
        "converged": len(results) - len(failed),
        "failed": len(failed),
        "stable": sum(1 for r in results if r.converged and r.record.get("stable")),
        "failures": [{"point": r.point, "values": r.values, "error": r.error} for r in failed[:20]],
        "events": sweep_events(grid, everything),
        "computed_points": sorted(r.point for r in computed),
        "repaired": repair,
        "workers": workers,
        "elapsed_s": elapsed,
        "points_per_s": (len(computed) / elapsed) if elapsed > 0 else None,
        "solve_s": solve_time,
        "status": status,
    }
    return summary


def sweep_events(grid: Grid, results: Mapping[tuple, PointResult]) -> list[dict]:
    """Events between neighbours along the first axis: unit-circle crossings, existence ends, flags."""
    name = grid.names[0]
    events = []
    for line in grid.lines(None):
        for ia, ib in zip(line[:-1], line[1:]):
            a, b = results.get(ia), results.get(ib)
            if a is None or b is None:
                continue
            la, lb = a.values[name], b.values[name]
            fixed_rest = {k: v for k, v in a.values.items() if k != name}
            new = []
            if a.converged and b.converged:
                new += [e.as_dict() for e in events_between_points(name, la, multipliers_of(a.record), lb,
                                                                    multipliers_of(b.record))]
                fa, fb = set(a.record.get("flags", [])), set(b.record.get("flags", []))
                for flag in sorted(fa ^ fb):
                    new.append({"kind": "flag", "flag": flag, "parameter": name,
                                "change": "appears" if flag in fb else "disappears",
                                "value": 0.5 * (la + lb), "bracket": [la, lb]})
            elif a.converged != b.converged:
                new.append({"kind": "existence", "parameter": name, "value": 0.5 * (la + lb), "bracket": [la, lb],
                            "change": "ends" if a.converged else "begins",
                            "detail": (b.error if a.converged else a.error)})
            for e in new:
                if fixed_rest:
                    e["at"] = fixed_rest
                if isinstance(e.get("multiplier"), complex):
                    m = e["multiplier"]
                    e["multiplier"] = {"re": m.real, "im": m.imag, "abs": abs(m)}
            events += new
    return events


def load_sweep(out_dir) -> tuple[dict, list[dict]]:
    """(metadata, [one dict per point: CSV row fields + its spectra entry]) sorted by point."""
    out = Path(out_dir)
    meta = json.loads((out / "metadata.json").read_text(encoding="utf-8"))
    spectra = {}
    lines, _ = complete_lines(out / "spectra.jsonl")
    for ln in lines:
        if ln.strip():
            obj = json.loads(ln)
            spectra.setdefault(int(obj["point"]), obj)
    rows = []
    csv_lines, _ = complete_lines(out / "results.csv")
    for rec in csv.DictReader(io.StringIO("\n".join(csv_lines) + "\n")):
        point = int(rec["point"])
        rows.append({**rec, "point": point, "spectrum": spectra.get(point)})
    rows.sort(key=lambda r: r["point"])
    return meta, rows
