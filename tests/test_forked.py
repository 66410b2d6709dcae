"""stability.forked: a computation in a forked child gives the parent's own result, its
exceptions, and runs inline where a fork is unsafe (other threads) or switched off."""
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from stability import forked
from stability.forked import Forked

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="no os.fork on this platform")


@pytest.fixture
def alone(monkeypatch):
    """Two usable cores pretended; skip if another test left threads running in this process
    (then Forked rightly runs inline, and forking here would be the unsafe case)."""
    if threading.active_count() > 1:
        others = [t.name for t in threading.enumerate() if t is not threading.current_thread()]
        pytest.skip(f"other threads alive in the test process: {others}")
    monkeypatch.setattr(forked, "_usable_cores", lambda: 2)


def _work():
    rng = np.random.default_rng(3)
    a = rng.standard_normal((40, 40))
    return {"pid": os.getpid(), "eig": np.linalg.eigvals(a), "value": complex(1, 2)}


def test_a_forked_result_is_the_inline_result_and_comes_from_another_process(alone, monkeypatch):
    with Forked(_work) as job:
        assert job.forked
        out = job.result()
    here = _work()
    assert out["pid"] != os.getpid()
    np.testing.assert_array_equal(out["eig"], here["eig"])   # the same code on the same numbers
    assert out["value"] == here["value"]


def test_the_childs_exception_is_raised_in_the_parent(alone, monkeypatch):

    def fail():
        raise ValueError("decay_hops = -1: bad")

    with Forked(fail) as job:
        assert job.forked
        with pytest.raises(ValueError, match="decay_hops = -1"):
            job.result()


def test_an_exception_that_does_not_pickle_arrives_as_a_runtime_error_naming_it(alone, monkeypatch):

    class Unpicklable(Exception):
        def __reduce__(self):
            raise TypeError("no")

    def fail():
        raise Unpicklable("the trajectory")

    with Forked(fail) as job:
        with pytest.raises(RuntimeError, match="Unpicklable: the trajectory"):
            job.result()


def test_inline_when_switched_off_when_one_core_or_when_other_threads_run(monkeypatch):
    monkeypatch.setattr(forked, "_usable_cores", lambda: 2)
    monkeypatch.setenv(forked.PARALLEL_ENV, "0")
    job = Forked(_work)
    assert not job.forked and job.result()["pid"] == os.getpid()
    monkeypatch.delenv(forked.PARALLEL_ENV)
    monkeypatch.setattr(forked, "_usable_cores", lambda: 1)
    assert not Forked(_work).forked
    monkeypatch.setattr(forked, "_usable_cores", lambda: 2)
    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:
        job = Forked(_work)
        assert not job.forked and job.result()["pid"] == os.getpid()
    finally:
        stop.set()
        other.join()


def test_leaving_the_block_early_stops_the_child(alone, monkeypatch):
    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        with Forked(lambda: time.sleep(30)) as job:
            pid = job._pid
            raise KeyboardInterrupt
    assert time.perf_counter() - t0 < 5
    with pytest.raises(ProcessLookupError):   # reaped, not left running or a zombie
        os.kill(pid, 0)


def test_a_fixed_points_decay_check_forked_is_the_inline_one_and_decays_at_the_multiplier(alone, monkeypatch):
    """The kicked ball's deviations shrink by e per bounce (its one multiplier): the forked decay
    check must report exactly what the inline one does, and that rate."""
    from stability import fixed_point
    from toy_systems import kicked_ball

    system, section = kicked_ball()
    p = [9.81, 0.5, 2.0]
    fp = fixed_point(system, section, p, [0.5], decay_hops=12, decay_perturbation=1e-2)
    assert "check_decay_waited" in fp.timings          # it did run in a child
    monkeypatch.setenv(forked.PARALLEL_ENV, "0")
    inline = fixed_point(system, section, p, [0.5], decay_hops=12, decay_perturbation=1e-2)
    assert "check_decay_waited" not in inline.timings
    a, b = fp.checks["decay"], inline.checks["decay"]
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    assert a["fitted_rate_per_hop"] == pytest.approx(0.5, rel=1e-4)   # 1e-2 off: the map is not linear


def test_the_fork_tests_run_in_a_fresh_process_when_this_one_has_threads():
    """Dask leaves idle threads in the test process (``Dask-Offload_0``, ``tqdm_monitor``), and
    Forked rightly runs inline there: the tests above then skip. So that they are never skipped
    in the suite, this runs them again in a fresh interpreter, which has no such threads."""
    if threading.active_count() == 1:
        pytest.skip("no other threads here: the fork tests above ran in this process")
    out = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", __file__,
                          "-k", "not fresh_process"], capture_output=True, text=True,
                         cwd=Path(__file__).resolve().parents[1], timeout=600)
    assert out.returncode == 0 and "6 passed" in out.stdout, out.stdout[-2000:]

