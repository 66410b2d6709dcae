"""Compiled CasADi functions and their on-disk cache (stability.compiled), on tiny functions."""
import json
import os
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

from robots.registry import get_model
from stability import compiled, fixed_point, simulate
from stability.poincare import PoincareMap
from stability.system import FastFunction, NumericSystem
from studies.cli import main

needs_compiler = pytest.mark.skipif(compiled.find_compiler() is None, reason="no C compiler on PATH")


def _hopper():
    return get_model("hopper")


def _stance_field(name="f_stance"):
    hopper = _hopper()
    x, p = hopper.system.symbols()
    return ca.Function(name, [x, p], [hopper.system.modes["stance"].vector_field(x, p)])


def _hopper_parameters():
    hopper = _hopper()
    return hopper.vector(hopper.resolve({"kt": 3.0, "c": 11.9}))


def _stats_delta(before):
    now = compiled.STATS
    return {k: getattr(now, k) - getattr(before, k) for k in ("compiled", "disk_hits", "memory_hits", "fallbacks")}


def _snapshot():
    return compiled.CompileStats(**vars(compiled.STATS))


@needs_compiler
def test_compiled_function_and_its_derivatives_equal_the_vm_to_round_off(cache):
    f = _stance_field()
    before = _snapshot()
    fc = compiled.compile_function(f, derivatives=True, policy="always")
    assert compiled.is_compiled(fc) and not compiled.is_compiled(f)
    assert _stats_delta(before)["compiled"] == 1
    rng = np.random.default_rng(1)
    p = _hopper_parameters()
    fast, fast_c = FastFunction(f), FastFunction(fc)
    for _ in range(20):
        x = rng.normal(size=2)
        np.testing.assert_allclose(fast_c(x, p), fast(x, p), rtol=1e-14, atol=1e-14)
    # the derivatives CVODES uses come from the library (fwd1_, jac_), not from the VM
    xm, pm = ca.MX.sym("x", 2), ca.MX.sym("p", p.size)
    jac = [ca.Function("J", [xm, pm], [ca.jacobian(g(xm, pm), xm)]) for g in (f, fc)]
    x = np.array([0.03, -0.4])
    np.testing.assert_allclose(np.array(jac[1](x, p)), np.array(jac[0](x, p)), rtol=1e-13, atol=1e-14)


@needs_compiler
def test_a_second_process_loads_the_library_and_compiles_nothing(cache):
    compiled.compile_function(_stance_field(), policy="always")
    (entry,) = cache.glob("*.so")
    mtime = entry.stat().st_mtime_ns
    code = ("import json; from stability import compiled; from tests.test_compiled import _stance_field; "
            "f = compiled.compile_function(_stance_field(), policy='always'); "
            "print(json.dumps({'stats': vars(compiled.STATS), 'compiled': compiled.is_compiled(f)}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=os.path.dirname(os.path.dirname(__file__)), env=os.environ.copy())
    result = json.loads(out.stdout)
    assert result["compiled"] and result["stats"]["compiled"] == 0 and result["stats"]["disk_hits"] == 1
    assert list(cache.glob("*.so")) == [entry] and entry.stat().st_mtime_ns == mtime


@needs_compiler
def test_concurrent_processes_compile_one_entry_once(cache):
    code = ("import json; from stability import compiled; from tests.test_compiled import _stance_field; "
            "compiled.compile_function(_stance_field('f_race'), derivatives=True, policy='always'); "
            "print(json.dumps(vars(compiled.STATS)))")
    root = os.path.dirname(os.path.dirname(__file__))
    procs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, cwd=root,
                              env=os.environ.copy()) for _ in range(2)]
    stats = [json.loads(p.communicate(timeout=120)[0]) for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert sorted(s["compiled"] for s in stats) == [0, 1] and sum(s["disk_hits"] for s in stats) == 1
    assert len(list(cache.glob("*.so"))) == 1
    assert not [p for p in cache.iterdir() if p.name.startswith(".") or p.name.endswith(".tmp")]


def test_without_a_compiler_everything_runs_in_the_vm(cache, tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))   # no gcc, no cc
    monkeypatch.delenv("CC", raising=False)
    assert compiled.find_compiler() is None
    f = _stance_field()
    assert compiled.compile_function(f, derivatives=True, policy="always") is f
    hopper, p = _hopper(), _hopper_parameters()
    fp = fixed_point(hopper.system, hopper.section, p, [0.1], check=False)
    pmap = PoincareMap(hopper.system, hopper.section, fp.sequence, compile="always")
    assert abs(pmap.with_jacobian(fp.z, p, fp.durations).jacobian[0, 0] - 0.75714253) < 1e-8
    assert not cache.exists()


def test_compile_off_by_environment_and_bad_values_named(cache, monkeypatch):
    monkeypatch.setenv(compiled.COMPILE_ENV, "0")
    assert compiled.resolve_policy() == "never"
    f = _stance_field()
    assert compiled.compile_function(f) is f and not cache.exists()
    with compiled.policy_override("always"):
        assert compiled.resolve_policy() == "always"
        with compiled.policy_override("auto"):
            assert compiled.resolve_policy() == "auto"
        assert compiled.resolve_policy() == "always"
    assert compiled.resolve_policy() == "never"
    monkeypatch.setenv(compiled.COMPILE_ENV, "maybe")
    with pytest.raises(ValueError, match="TRIPEDAL_COMPILE='maybe'"):
        compiled.resolve_policy()
    with pytest.raises(ValueError, match="compile policy = 'sometimes'"):
        compiled.resolve_policy("sometimes")


def test_a_failing_compiler_falls_back_with_a_warning(cache, tmp_path, monkeypatch):
    broken = tmp_path / "broken-cc"
    broken.write_text("#!/bin/sh\necho 'broken-cc: cannot compile' >&2\nexit 1\n")
    broken.chmod(0o755)
    monkeypatch.setenv("CC", str(broken))
    f = _stance_field("f_broken")
    before = _snapshot()
    with pytest.warns(RuntimeWarning, match="compiling 'f_broken' failed.*broken-cc: cannot compile"):
        assert compiled.compile_function(f, policy="always") is f
    assert _stats_delta(before)["fallbacks"] == 1
    assert not list(cache.glob("*.so")) and not [p for p in cache.iterdir() if p.name.startswith(".")]


@needs_compiler
def test_auto_compiles_only_large_functions(cache):
    f = _stance_field()
    assert f.n_instructions() < compiled.AUTO_MIN_INSTRUCTIONS
    assert compiled.compile_function(f, policy="auto") is f
    x = ca.SX.sym("x")
    y = x
    for k in range(compiled.AUTO_MIN_INSTRUCTIONS):
        y = ca.sin(y) + 1e-3 * k
    big = ca.Function("big", [x], [y])
    big_c = compiled.compile_function(big, policy="auto")
    assert compiled.is_compiled(big_c)
    assert abs(float(big_c(0.3)) - float(big(0.3))) < 1e-12


@needs_compiler
def test_compiled_map_and_simulation_match_the_vm(cache):
    hopper, p = _hopper(), _hopper_parameters()
    fp = fixed_point(hopper.system, hopper.section, p, [0.1], check=False)
    vm = PoincareMap(hopper.system, hopper.section, fp.sequence, compile="never").with_jacobian(fp.z, p, fp.durations)
    before = _snapshot()
    cc = PoincareMap(hopper.system, hopper.section, fp.sequence, compile="always").with_jacobian(fp.z, p, fp.durations)
    assert _stats_delta(before)["compiled"] == 1   # the integrated stance segment, with its derivatives
    np.testing.assert_allclose(cc.z_next, vm.z_next, rtol=0, atol=1e-12)
    np.testing.assert_allclose(cc.jacobian, vm.jacobian, rtol=0, atol=1e-10)
    num = NumericSystem.build(hopper.system, "always")
    assert compiled.is_compiled(num.vector_fields["stance"].fn)
    runs = {}
    for policy in ("never", "always"):
        with compiled.policy_override(policy):
            runs[policy] = simulate(hopper.system, [0.1, 0.0], p, "flight", t_max=3.0, start_guard="apex")
    assert [e.guard for e in runs["never"].events] == [e.guard for e in runs["always"].events]
    np.testing.assert_allclose([e.time for e in runs["always"].events], [e.time for e in runs["never"].events],
                               rtol=0, atol=1e-12)


@needs_compiler
def test_cache_info_and_clear_on_the_command_line(cache, capsys):
    assert main(["cache", "info", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["directory"] == str(cache) and info["entries"] == 0 and info["bytes"] == 0
    assert info["compiler"] == compiled.find_compiler()
    compiled.compile_function(_stance_field("f_one"), policy="always")
    compiled.compile_function(_stance_field("f_two"), policy="always")
    assert main(["cache", "info"]) == 0
    text = capsys.readouterr().out
    assert str(cache) in text and "entries    : 2" in text and "compiler   : " + compiled.find_compiler() in text
    assert main(["cache", "clear"]) == 0
    assert "removed 2 compiled libraries and 0 built functions" in capsys.readouterr().out
    assert not list(cache.glob("*.so")) and compiled.cache_info()["entries"] == 0
    before = _snapshot()
    compiled.compile_function(_stance_field("f_one"), policy="always")   # cleared: compiled again
    assert _stats_delta(before)["compiled"] == 1
