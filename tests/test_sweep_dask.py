"""Sweeps on a dask.distributed cluster: the same results as a local run, streamed, and no point lost
when a worker dies.  A real two-process LocalCluster on loopback, shared by the module."""
import csv
import json
import os
import socket
import sys
import time

import pytest

from stability.sweep import Grid, iter_sweep, sweep
from stability.sweep_dask import WORKER_LOST
from studies.jobs.sweep import parse_vary, run_sweep

# the scheduler gives up on a line after its workers died twice (the default, 3, makes the test slower)
ALLOWED_FAILURES = 1


@pytest.fixture(scope="module")
def scheduler():
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, processes=True, threads_per_worker=1, host="127.0.0.1",
                      dashboard_address=None, scheduler_kwargs={"allowed_failures": ALLOWED_FAILURES}) as cluster:
        yield cluster.scheduler_address


# -- point solvers, top-level so that the workers can import them --------------------------------

def chain_solve(values, previous):
    """A toy point: its record carries the warm-start chain, so a reordering would show."""
    a, b = values["a"], values["b"]
    if a < 0:
        raise ValueError(f"no solution for a = {a}")
    seed = None if previous is None else previous["v"]
    return {"v": a * b + (0.0 if seed is None else 1e-3 * seed), "seed": seed}


class DieAt:
    """chain_solve, except that the worker process dies (os._exit, as a segfault or the OOM killer would)
    at the point ``at``: the first time only if ``marker`` is a path (created before dying), else every time."""

    def __init__(self, at: dict, marker: str | None = None):
        self.at, self.marker = at, marker

    def __call__(self, values, previous):
        if values == self.at and (self.marker is None or not os.path.exists(self.marker)):
            if self.marker is not None:
                open(self.marker, "w").close()
            os._exit(17)
        return chain_solve(values, previous)


class WaitForFile:
    """chain_solve, but the last point of the line waits until ``path`` exists (at most 20 s)."""

    def __init__(self, last: float, path: str):
        self.last, self.path = last, path

    def __call__(self, values, previous):
        if values["a"] == self.last:
            deadline = time.monotonic() + 20.0
            while not os.path.exists(self.path):
                if time.monotonic() > deadline:
                    raise TimeoutError("the first point of the line never reached the client before the line ended")
                time.sleep(0.02)
        return chain_solve(values, previous)


class Abort(BaseException):
    """Not an Exception: the engine does not record it as a failed point, it escapes the task."""


def abort_solve(values, previous):
    raise Abort(f"aborted at {values}")


def outcome(results):
    return sorted((r.index, r.converged, r.record, r.error, r.start, r.notes) for r in results)


# -- the engine --------------------------------------------------------------------------------------

def test_cluster_sweep_equals_the_local_one(scheduler):
    grid = Grid.from_axes([("a", [-1.0, 0.0, 1.0, 2.0, 3.0]), ("b", [1.0, 2.0, 3.0])])
    on_cluster = sweep(chain_solve, grid, scheduler=scheduler)
    assert [r.point for r in on_cluster] == list(range(grid.size))
    assert outcome(on_cluster) == outcome(sweep(chain_solve, grid, workers=1))
    assert outcome(sweep(chain_solve, grid, scheduler=scheduler, line_length=2)) == \
           outcome(sweep(chain_solve, grid, workers=2, line_length=2, mp_context="spawn"))  # no fork beside the cluster's threads


def test_cluster_sweep_skips_done_points_and_seeds_from_them(scheduler):
    grid = Grid.from_axes([("a", [0.0, 1.0, 2.0, 3.0]), ("b", [1.0])])
    full = sweep(chain_solve, grid, workers=1)
    done = {r.index: r for r in full[:2]}
    rest = list(iter_sweep(chain_solve, grid, done=done, scheduler=scheduler))
    assert outcome(rest) == outcome(full[2:])
    assert list(iter_sweep(chain_solve, grid, done={r.index: r for r in full}, scheduler=scheduler)) == []


def test_points_stream_back_before_their_line_ends(scheduler, tmp_path):
    # one line of four points; its last point is solved only once the client has received the first
    grid = Grid.from_axes([("a", [0.0, 1.0, 2.0, 3.0]), ("b", [1.0])])
    release = tmp_path / "first-point-arrived"
    arrived = []
    for res in iter_sweep(WaitForFile(3.0, str(release)), grid, scheduler=scheduler):
        arrived.append(res)
        release.touch()
    assert [r.index for r in arrived][0] == (0, 0)
    assert all(r.converged for r in arrived), [r.error for r in arrived]
    assert outcome(arrived) == outcome(sweep(chain_solve, grid))


def test_a_worker_that_dies_mid_line_loses_no_point(scheduler, tmp_path):
    grid = Grid.from_axes([("a", [0.0, 1.0, 2.0, 3.0, 4.0]), ("b", [1.0, 2.0, 3.0])])
    marker = tmp_path / "died-once"
    results = list(iter_sweep(DieAt({"a": 3.0, "b": 2.0}, str(marker)), grid, scheduler=scheduler))
    assert marker.exists()                                            # a worker did die
    assert sorted(r.point for r in results) == list(range(grid.size))  # every point, exactly once
    assert outcome(results) == outcome(sweep(chain_solve, grid))      # its line was solved again, the same


def test_a_line_whose_workers_keep_dying_is_recorded_as_failed(scheduler):
    grid = Grid.from_axes([("a", [0.0, 1.0, 2.0, 3.0, 4.0]), ("b", [1.0])])
    results = {r.values["a"]: r for r in iter_sweep(DieAt({"a": 2.0, "b": 1.0}), grid, scheduler=scheduler)}
    assert sorted(results) == [0.0, 1.0, 2.0, 3.0, 4.0]                 # every point, exactly once
    assert results[0.0].converged and results[1.0].converged           # streamed before the deaths
    for a in (2.0, 3.0, 4.0):
        r = results[a]
        assert not r.converged and r.start == WORKER_LOST and r.record is None
        assert r.error.startswith("worker lost: KilledWorker:")
        assert f"on {ALLOWED_FAILURES + 1} different workers" in r.error


def test_a_task_that_escapes_the_engine_is_raised(scheduler):
    grid = Grid.from_axes([("a", [0.0, 1.0])])
    with pytest.raises(Abort, match="aborted at"):
        list(iter_sweep(abort_solve, grid, scheduler=scheduler))


def test_bad_or_missing_scheduler_is_named(monkeypatch):
    import stability.sweep_dask as sweep_dask

    grid = Grid.from_axes([("a", [0.0])])
    with pytest.raises(ValueError, match="scheduler 'localhost': expected a dask scheduler address like tcp://"):
        list(iter_sweep(chain_solve, grid, scheduler="localhost"))
    with socket.socket() as s:                   # a loopback port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setattr(sweep_dask, "CONNECT_TIMEOUT_S", 1.0)
    with pytest.raises(ConnectionError, match=f"scheduler 'tcp://127.0.0.1:{port}': no dask scheduler answered"):
        list(iter_sweep(chain_solve, grid, scheduler=f"tcp://127.0.0.1:{port}"))
    monkeypatch.setitem(sys.modules, "distributed", None)          # as if dask were not installed
    with pytest.raises(ModuleNotFoundError, match=r"pip install tripedal\[dask\]"):
        list(iter_sweep(chain_solve, grid, scheduler=f"tcp://127.0.0.1:{port}"))


# -- the sweep job and the command line ---------------------------------------------------------------

def rows(out):
    with open(out / "results.csv", newline="") as f:
        return {int(r["point"]): r for r in csv.DictReader(f)}


def spectra(out):
    return {s["point"]: s for s in map(json.loads, (out / "spectra.jsonl").read_text().splitlines())}


def assert_same_numbers(a, b, path="", tol=1e-10):
    """Equal structures, floats (also as CSV text) within tol; timings ignored."""
    if isinstance(a, dict) and isinstance(b, dict):
        assert sorted(a) == sorted(b), path
        for k in a:
            if k not in ("elapsed_s", "elapsed"):
                assert_same_numbers(a[k], b[k], f"{path}.{k}", tol)
    elif isinstance(a, list) and isinstance(b, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same_numbers(x, y, f"{path}[{i}]", tol)
    else:
        try:
            fa, fb = float(a), float(b)
        except (TypeError, ValueError):
            assert a == b, path
            return
        assert fa == pytest.approx(fb, rel=tol, abs=tol), path


def test_hopper_sweep_on_the_cluster_equals_the_local_one(scheduler, tmp_path):
    varies = [parse_vary("kt=2:7.5:5"), parse_vary("c=11.9:12.5:2")]
    local = run_sweep("hopper", varies, {}, tmp_path / "local", workers=1, progress=False)
    remote = run_sweep("hopper", varies, {}, tmp_path / "dask", scheduler=scheduler, progress=False)
    assert local["converged"] == remote["converged"] == 10 and remote["status"] == "complete"
    r_local, r_dask = rows(tmp_path / "local"), rows(tmp_path / "dask")
    assert sorted(r_local) == sorted(r_dask) == list(range(10))
    assert_same_numbers(r_local, r_dask)
    assert_same_numbers(spectra(tmp_path / "local"), spectra(tmp_path / "dask"))
    run = json.loads((tmp_path / "dask" / "metadata.json").read_text())["runs"][-1]
    assert run["scheduler"] == scheduler and run["workers"] is None


def test_points_lost_with_their_workers_are_solved_on_resume(tmp_path):
    out = tmp_path / "lost"
    varies = [parse_vary("kt=2:5:4")]
    run_sweep("hopper", varies, {"c": 11.9}, out, workers=1, progress=False)
    complete_rows, complete_spectra = rows(out), spectra(out)
    # as the cluster writes points 2 and 3 of a line whose workers kept dying
    lines = (out / "results.csv").read_text().splitlines(keepends=True)
    head = lines[0].strip().split(",")
    for k in (3, 4):
        cells = next(csv.reader([lines[k]]))
        rec = dict(zip(head, cells))
        rec.update({c: "" for c in head if c.startswith("section_") or c in ("apex_height", "period")})
        rec.update({"converged": "false", "start": WORKER_LOST, "error": "worker lost: KilledWorker: ..."})
        lines[k] = ",".join(rec[c] for c in head) + "\n"
    (out / "results.csv").write_text("".join(lines))
    summary = run_sweep("hopper", varies, {"c": 11.9}, out, workers=1, progress=False)
    assert summary["computed_points"] == [2, 3] and summary["repaired"]["retried_worker_lost"] == 2
    assert summary["repaired"]["dropped_orphan_spectra"] == 0
    assert_same_numbers(rows(out), complete_rows)
    assert_same_numbers(spectra(out), complete_spectra)


def test_cli_scheduler_flag(scheduler, tmp_path, capsys):
    from studies.cli import main

    out = tmp_path / "cli"
    argv = ["sweep", "hopper", "--vary", "kt=2:4:3", "--set", "c=11.9", "--out", str(out), "--quiet"]
    assert main(argv + ["--scheduler", scheduler]) == 0
    assert "3 converged, 0 failed" in capsys.readouterr().err and len(rows(out)) == 3
    assert main(argv + ["--scheduler", "nowhere"]) == 2
    assert "--scheduler 'nowhere': expected a dask scheduler address" in capsys.readouterr().err
    assert main(argv + ["--scheduler", scheduler, "--workers", "2"]) == 2
    assert "--workers 2 and --scheduler" in capsys.readouterr().err
