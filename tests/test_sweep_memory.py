"""Memory of a sweep: the job streams its points to disk and keeps only what its summary needs."""
import time
import tracemalloc

import numpy as np
import pytest

from stability.sweep import Grid, PointResult, iter_sweep
from studies.jobs import sweep as sweeps_module
from studies.jobs.sweep import parse_vary, run_sweep

POINTS = 200
HEAVY_BYTES = 512_000           # per point: held by the job, 200 points would be 100 MB


def heavy_points(solve, grid, *, done=None, **_):
    """An engine that solves nothing: each point's record carries a field the files do not store."""
    for index in grid.indices():
        if index in (done or {}):
            continue
        values = grid.values(index)
        record = {"section": {"chi": 0.05}, "apex_height": 0.23, "period": 0.5, "durations": [0.2, 0.3],
                  "multipliers": [{"re": 0.7, "im": 0.0, "abs": 0.7}], "max_abs_multiplier": 0.7, "stable": True,
                  "checks": {"jacobian_fd_max_rel_err": 1e-9}, "flags": [], "trajectory": bytes(HEAVY_BYTES)}
        yield PointResult(index, grid.flat(index), values, True, record, None, "warm", 0, [], 0.01)


def test_the_sweep_job_does_not_hold_the_records_it_has_written(tmp_path, monkeypatch):
    monkeypatch.setattr(sweeps_module, "iter_sweep", heavy_points)
    tracemalloc.start()
    try:
        summary = run_sweep("hopper", [parse_vary(f"kt=2:7.5:{POINTS}")], {"c": 11.9}, tmp_path / "s",
                            workers=1, progress=False, check=False)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert summary["converged"] == summary["stable"] == POINTS and summary["status"] == "complete"
    assert peak < 0.25 * POINTS * HEAVY_BYTES, f"peak {peak / 1e6:.0f} MB: the job holds its points' records"


def heavy_solve(values, previous):
    time.sleep(0.02)            # as a real point takes a while: the caller keeps up with the workers
    return {"a": values["a"], "payload": bytes(HEAVY_BYTES // 2)}


def test_the_engine_frees_each_point_once_yielded():
    # 48 lines of 2 points on two worker processes; each line also comes back whole when it ends.
    # Spawned, not forked: earlier tests (the dask cluster's) leave threads in this process, and a
    # forked worker can inherit one of their locks held and wait on it for ever (CI hung here once,
    # Dec 24 2026: the worker in a futex wait right after the fork, the pool waiting on it).
    grid = Grid.from_axes([("a", np.arange(2.0)), ("b", np.arange(48.0))])
    tracemalloc.start()
    try:
        arrived = sum(1 for _ in iter_sweep(heavy_solve, grid, workers=2, mp_context="spawn"))
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert arrived == grid.size
    held = grid.size * HEAVY_BYTES // 2
    assert peak < 0.5 * held, f"peak {peak / 1e6:.1f} MB of {held / 1e6:.0f} MB: the engine holds yielded points"


@pytest.mark.slow
def test_a_10000_point_template_sweep_stays_under_1_gb():
    from studies.benchmarks.memory import format_memory, measure_sweep_memory

    result = measure_sweep_memory(side=100)
    print(format_memory(result))
    assert "10000 converged, 0 failed" in result["sweep"]
    assert result["peak_tree_rss_mb"] < 1024, format_memory(result)
