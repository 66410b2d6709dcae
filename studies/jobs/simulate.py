"""The simulate job: hop a model from its starting state, write table, plot and animation.

One job for every model: what it writes comes from what the model declares
(``Model.trajectory_columns``, ``Model.plot_panels``, ``Model.skeleton``; see robots.model),
and the model's own facts are reported under generic keys (``options``, ``physics``).
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

import casadi as ca
import numpy as np

from robots.model import Model
from stability import SimulationError, simulate
from studies.analysis.animation import animate
from studies.store import write_csv


def run_simulation(model: Model, params: Mapping[str, float], hops: int = 10, out_dir=None,
                   dense_points: int = 200, animation: bool = True) -> dict:
    """Simulate ``hops`` returns to the section from the model's start (the paper's, for the hopper;
    the gait's three-legged pose dropped from 2 cm, for the Minitaur).

    Returns per-hop apex heights, the events and why the simulation stopped, the model's build
    ``options`` and, if it has diagnostics, its ``physics``; with ``out_dir``, also writes
    ``trajectory.csv``, ``trajectory.png`` and (if the model has a skeleton and ``animation``)
    ``animation.gif``.
    """
    sys_, sec = model.system, model.section
    p = model.vector(params)
    z0 = model.start_point(params)
    zs, ps = ca.SX.sym("z", sec.nz), ca.SX.sym("p", sys_.np)
    x0 = np.asarray(ca.Function("lift", [zs, ps], [sec.lift(zs, ps)])(z0, p)).reshape(-1)
    error = None
    try:
        traj = simulate(sys_, x0, p, sec.mode, t_max=model.max_period * hops, stop_at=(sec.mode, sec.guard),
                        stop_count=hops, start_guard=sec.guard, dense_points=dense_points,
                        max_events=model.solve.max_events_per_return * (hops + 1))
    except SimulationError as exc:
        # a stall or a Zeno execution: report the run up to it (the CLI then exits 3)
        traj = getattr(exc, "trajectory", None)
        if traj is None or not traj.segments:
            raise
        error = f"{type(exc).__name__}: {exc}"
    xs = ca.SX.sym("x", sys_.nx)
    project = ca.Function("project", [xs, ps], [sec.project(xs, ps)])
    apexes = [e for e in traj.events if (e.mode, e.guard) == (sec.mode, sec.guard)]
    apex_z = [np.asarray(project(e.state_before, p)).reshape(-1) for e in apexes]
    result = {
        "model": model.name,
        "options": {k: _plain(v) for k, v in model.options.items()},
        "parameters": dict(params),
        "start": dict(zip(sec.coordinate_names, z0.tolist())),
        "apex_heights": [model.apex_height(z, params) for z in apex_z],
        "apex_times": [e.time for e in apexes],
        "apex_section": [dict(zip(sec.coordinate_names, z.tolist())) for z in apex_z],
        "events": [{"time": e.time, "mode": e.mode, "guard": e.guard} for e in traj.events],
        "stopped": {"stopped": f"{hops} apexes reached", "time_limit": traj.reason,
                    "failure": traj.reason}.get(traj.status, traj.status),
        "status": traj.status,
        "duration_s": float(traj.t[-1]),
        "files": [],
    }
    if error is not None:
        result["simulation_error"] = error
    if model.diagnostics is not None:
        result["physics"] = model.diagnostics(traj, params)
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        header, rows = (model.trajectory_columns or state_columns)(traj, params)
        title = _title(result)
        result["files"].append(str(write_csv(out / "trajectory.csv", header, [_cells(r) for r in rows])))
        result["files"].append(str(plot(header, rows, model.plot_panels or state_panels(traj),
                                        out / "trajectory.png", title=title)))
        if model.skeleton is not None and animation:
            times = np.concatenate([seg.t for seg in traj.segments])
            states = np.vstack([seg.x for seg in traj.segments])
            result["files"].append(str(animate(times, states, model.skeleton, out / "animation.gif", title=title)))
    return result


def _title(result: dict) -> str:
    opts = ", ".join(f"{k} {v}" for k, v in result["options"].items() if v is not None)
    return (f"{result['model']}{f' ({opts})' if opts else ''}: {len(result['apex_heights'])} apexes, "
            f"{result['stopped']}")


def _plain(value):
    """An option's value for the report: JSON's own types as they are, anything else (a sentinel
    such as the robot's "the gait's missing leg") as its text."""
    return value if value is None or isinstance(value, (str, bool, int, float)) else str(value)


def _cells(row) -> list:
    """The row as text: 12 significant digits, the time (first column) 17, i.e. exactly: contact
    events can be microseconds apart and are sampled densely, so a rounded time would swamp any
    derivative taken from the table (the momentum-balance checks take them)."""
    return [c if isinstance(c, str) else f"{float(c):.17g}" if i == 0 else f"{float(c):.12g}"
            for i, c in enumerate(row)]


def _unit(unit: str) -> str:
    return unit.replace("/", "per")


def state_columns(traj, params) -> tuple[list[str], list[list]]:
    """The default table: time, mode and the states (``name_unit``)."""
    units = {s.name: s.unit for s in traj.system.states}
    header = ["time_s", "mode"] + [f"{n}_{_unit(units[n])}".rstrip("_") for n in traj.system.state_names]
    rows = [[float(t), seg.mode, *map(float, x)] for seg in traj.segments for t, x in zip(seg.t, seg.x)]
    return header, rows


def state_panels(traj) -> tuple[tuple[str, tuple[str, ...]], ...]:
    """The default plot: one panel per state against time, then the phase portrait of the first
    two states (a panel whose one column reads "Y vs X")."""
    units = {s.name: s.unit for s in traj.system.states}
    cols = [f"{n}_{_unit(units[n])}".rstrip("_") for n in traj.system.state_names]
    panels = tuple((f"{n} [{units[n]}]", (c,)) for n, c in zip(traj.system.state_names, cols))
    if len(cols) >= 2:
        panels += (("phase portrait", (f"{cols[1]} vs {cols[0]}",)),)
    return panels


def plot(header, rows, panels, path: Path, title: str = "") -> Path:
    """Draw ``panels`` of the table: each column against time (the first column), or, for a
    column "Y vs X", Y against X. A one-column panel is coloured by mode (if the table has a
    "mode" column), a panel of several columns one colour per column."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    index = {c: i for i, c in enumerate(header)}
    mode_col = index.get("mode")
    modes = [r[mode_col] for r in rows] if mode_col is not None else [""] * len(rows)
    mode_colours = {m: f"C{i % 10}" for i, m in enumerate(dict.fromkeys(modes))}
    # runs of consecutive samples in one mode (a new run where the mode changes or time steps back)
    runs, start = [], 0
    for k in range(1, len(rows) + 1):
        if k == len(rows) or modes[k] != modes[k - 1]:
            runs.append((start, k))
            start = k

    def values(name):
        return np.array([float(r[index[name]]) for r in rows])

    n = len(panels)
    fig, axes = plt.subplots(n, 1, figsize=(8, 2.0 * n + 0.4), constrained_layout=True, squeeze=False)
    for ax, (panel_title, cols) in zip(axes[:, 0], panels):
        for j, col in enumerate(cols):
            y_name, _, x_name = col.partition(" vs ")
            x = values(x_name) if x_name else values(header[0])
            y = values(y_name)
            if len(cols) == 1:
                for a, b in runs:
                    ax.plot(x[a:b], y[a:b], color=mode_colours[modes[a]], lw=1.1)
            else:
                ax.plot(x, y, color=f"C{j % 10}", lw=1.1, label=y_name)
            ax.set_xlabel(x_name or header[0])
            if len(cols) == 1 and x_name:
                ax.set_ylabel(y_name)
        if len(cols) > 1:
            ax.legend(loc="upper right", fontsize=7, ncol=min(len(cols), 4))
        ax.set_title(panel_title, fontsize=9)
    if mode_col is not None and len(mode_colours) <= 10 and any(len(c) == 1 for _, c in panels):
        for m, c in mode_colours.items():
            axes[0, 0].plot([], [], color=c, label=m)
        axes[0, 0].legend(loc="upper right", fontsize=7)
    fig.suptitle(title, fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def format_simulation(result: dict) -> str:
    """The human summary: apexes and why it stopped, the model's options and physics (speed,
    drift) where it reports them, one line per apex height, the files written."""
    lines = [f"{result['model']}: {len(result['apex_heights'])} apexes, stopped: {result['stopped']}"]
    facts = [f"{k.replace('_', ' ')} {v}" for k, v in result.get("options", {}).items() if v is not None]
    physics = result.get("physics") or {}
    for key, label, unit in (("fore_aft_speed", "fore-aft speed", "m/s"), ("yaw_drift", "yaw drift", "rad")):
        if isinstance(physics.get(key), (int, float)):
            facts.append(f"{label} {physics[key]:.4f} {unit}")
    if facts:
        lines.append("  " + ", ".join(facts))
    if isinstance(physics.get("contact"), dict):
        from studies.jobs.orbit import format_contact
        lines.append(format_contact(physics["contact"]))
    lines += [f"  apex {i:3d}: {h:.6f} m" for i, h in enumerate(result["apex_heights"], 1)]
    if result.get("files"):
        lines.append(f"  wrote {', '.join(result['files'])}")
    return "\n".join(lines)
