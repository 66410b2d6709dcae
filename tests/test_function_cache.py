"""stability.function_cache: built functions kept on disk under a system's fingerprint, and the
compiled libraries keyed by the same identity (loaded without building anything)."""
import casadi as ca
import numpy as np
import pytest

from stability import FALLING, Guard, HybridSystem, Mode, Variable, compiled, function_cache, simulate

needs_compiler = pytest.mark.skipif(compiled.find_compiler() is None, reason="no C compiler on PATH")


def _ball(fingerprint, builds: list, drag: float = 0.05):
    """A ball with air drag; every build of its vector field or guards is appended to ``builds``."""
    def field(x, p):
        builds.append("f")
        return ca.vertcat(x[1], -p[0] - drag * x[1] * ca.fabs(x[1]))

    def height(x, p):
        builds.append("g")
        return x[0]

    air = Mode("air", field, (Guard("impact", height, FALLING, next_mode="air",
                                    reset=lambda x, p: ca.vertcat(x[0], -p[1] * x[1])),
                              Guard("apex", lambda x, p: x[1], FALLING, next_mode="air")))
    return HybridSystem("ball", (Variable("h", "m"), Variable("v", "m/s")), (Variable("g"), Variable("e")),
                        {"air": air}, fingerprint=fingerprint)


def _run(system):
    return simulate(system, [1.0, 0.0], [9.81, 0.9], "air", t_max=2.0, start_guard="apex")


def test_a_fingerprinted_system_builds_once_per_machine(cache):
    first_builds, second_builds = [], []
    a = _run(_ball("print-1", first_builds))
    assert first_builds and list((cache / "functions").rglob("*.casadi"))
    b = _run(_ball("print-1", second_builds))          # a new process would see the same files
    assert second_builds == []                           # nothing rebuilt: loaded from disk
    np.testing.assert_array_equal([e.time for e in a.events], [e.time for e in b.events])


def test_another_fingerprint_or_none_rebuilds(cache):
    _run(_ball("print-1", []))
    other, unprinted = [], []
    # a different fingerprint stands for a different model: its functions must not be reused,
    # even where (as here, a different drag) the builders would write different expressions
    a = _run(_ball("print-2", other, drag=0.5))
    assert other
    b = _run(_ball("print-1", [], drag=0.05))
    assert a.events[1].time != pytest.approx(b.events[1].time, abs=1e-6)
    _run(_ball(None, unprinted))
    assert unprinted


def test_the_cache_can_be_switched_off(cache, monkeypatch):
    monkeypatch.setenv(function_cache.FUNCTION_CACHE_ENV, "0")
    builds = []
    _run(_ball("print-1", []))
    _run(_ball("print-1", builds))
    assert builds and not (cache / "functions").exists()


def test_an_unreadable_entry_is_rebuilt_with_a_warning(cache):
    _run(_ball("print-1", []))
    for path in (cache / "functions").rglob("*.casadi"):
        path.write_text("not a casadi function")
    builds = []
    with pytest.warns(RuntimeWarning, match="could not be read"):
        _run(_ball("print-1", builds))
    assert builds
    again = []
    _run(_ball("print-1", again))                        # rewritten, readable again
    assert again == []


def test_the_source_fingerprint_follows_the_files(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "a.py").write_text("X = 1\n")
    (pkg / "notes.txt").write_text("not code")
    first = function_cache.source_fingerprint(pkg)
    (pkg / "notes.txt").write_text("still not code")
    assert function_cache.source_fingerprint(pkg) == first
    (pkg / "a.py").write_text("X = 2\n")
    assert function_cache.source_fingerprint(pkg) != first
    (pkg / "a.py").write_text("X = 1\n")
    (pkg / "data.toml").write_text("k = 1\n")
    assert function_cache.source_fingerprint(pkg) != first


def test_the_robot_fingerprint_names_its_construction():
    from robots.minitaur.robot import build_robot
    a, b = build_robot(contact="pinned"), build_robot(contact="pinned")
    assert a.fingerprint() == b.fingerprint()
    assert build_robot(contact="coulomb").fingerprint() != a.fingerprint()
    assert build_robot(contact="pinned", calibration="template").fingerprint() != a.fingerprint()
    assert build_robot("tripedal-fore-aft", contact="pinned").fingerprint() != a.fingerprint()


@needs_compiler
def test_a_compiled_library_is_found_by_identity_without_building(cache, monkeypatch):
    x = ca.SX.sym("x", 3)
    calls = []

    def build():
        calls.append(1)
        return [ca.Function("poly_fc", [x], [ca.vertcat(*[x[i] ** (i + 2) for i in range(3)])])]

    first = compiled.compile_functions(build, label="fc-test", policy="always", identity="id-1", names=["poly_fc"])
    assert calls == [1] and compiled.is_compiled(first[0])
    compiled._LOADED.clear()                              # as in a new process
    second = compiled.compile_functions(build, label="fc-test", policy="always", identity="id-1", names=["poly_fc"])
    assert calls == [1] and compiled.is_compiled(second[0])
    np.testing.assert_allclose(np.asarray(second[0]([1.5, 2.0, -1.0])).reshape(-1), [1.5 ** 2, 2.0 ** 3, 1.0])
    before = compiled.STATS.compiled
    compiled._LOADED.clear()
    compiled.compile_functions(build, label="fc-test", policy="always", identity="id-2", names=["poly_fc"])
    # another identity builds its functions; the same functions find their library: no compile
    assert calls == [1, 1] and compiled.STATS.compiled == before
    vm = compiled.compile_functions(build, label="fc-test", policy="never", identity="id-1", names=["poly_fc"])
    assert not compiled.is_compiled(vm[0]) and calls == [1, 1, 1]
    with pytest.raises(ValueError, match="needs identity and names"):
        compiled.compile_functions(build, label="fc-test", policy="always")


def test_cache_info_and_clear_count_the_built_functions(cache, capsys):
    import json
    from studies.cli import main
    _run(_ball("print-1", []))
    assert main(["cache", "info", "--json"]) == 0
    entries = json.loads(capsys.readouterr().out)["functions"]["entries"]
    assert entries >= 3                                   # f and guards, a guard gradient, a reset
    assert main(["cache", "info"]) == 0
    assert f"functions  : {entries} built functions" in capsys.readouterr().out
    assert main(["cache", "clear"]) == 0
    assert f"and {entries} built functions" in capsys.readouterr().out
    assert function_cache.info()["entries"] == 0
    builds = []
    _run(_ball("print-1", builds))
    assert builds                                         # cleared: built again


def test_stale_generations_are_pruned_when_a_new_one_is_written(cache):
    import os
    import time
    _run(_ball("old-print", []))
    _run(_ball("recent-print", []))
    root = cache / "functions"
    assert {d.name for d in root.iterdir()} == {"old", "recent"}
    past = time.time() - 2 * function_cache.STALE_AFTER_S
    os.utime(root / "old", (past, past))
    function_cache._PRUNED.discard("new")
    _run(_ball("new-print", []))
    assert {d.name for d in root.iterdir()} == {"recent", "new"}   # "recent" is younger than a day
