"""`tripedal bench`: its sections, what --quick leaves out, and the hopper's compiled-vs-VM benchmark."""
import json
import sys

import pytest

from stability import compiled
from studies.benchmarks import bench, compiled as benchmark_compiled, dynamics as benchmark_dynamics, templates as benchmark
from studies.cli import main

needs_compiler = pytest.mark.skipif(compiled.find_compiler() is None, reason="no C compiler on PATH")

TEMPLATE_ROW = {"model": "hopper", "case": {"kt": 5.5}, "tripedal_s": 0.02, "tripedal_first_call_s": 0.03,
                "baseline_s": 0.03, "baseline_method": "fsolve", "ratio": 1.5, "multiplier_abs_diff": 1e-9}
DYNAMICS_ROW = {"function": "forward dynamics (flight)", "pinocchio_us": 3.0, "casadi_vm_us": 6.0,
                "casadi_compiled_us": 2.5, "compile_s": 0.0, "cache": "warm"}
SCALING = {"grid": {"kt": [2.0, 7.5, 3], "c": [11.9, 12.5, 2]}, "points": 6, "cpus": 2, "quick": True,
           "rows": [{"executor": "local, 1 worker", "points": 6, "converged": 6, "elapsed_s": 0.5,
                     "points_per_s": 12.0, "speedup": 1.0}],
           "identical": True, "load_before": [0.1, 0.1, 0.1], "load_after": [0.2, 0.1, 0.1]}


def _hopper_result():
    row = {"compiled": True, "libraries_compiled": 0, "libraries_loaded": 3, "compile_s": 0.0, "build_s": 0.1,
           "fixed_point_s": 0.02, "baseline_s": 0.03, "ratio_baseline_over_this": 1.5, "vector_field_us": 0.7,
           "map_value_ms": 0.6, "map_jacobian_ms": 2.5}
    return {"case": {"kt": 5.5, "c": 11.9}, "policies": {"never": row, "always": row},
            "compiled_over_vm": {"fixed_point_s": 1.0, "vector_field_us": 1.0, "map_value_ms": 1.0,
                                 "map_jacobian_ms": 1.0}, "multiplier_compiled_minus_vm": 0.0}


@pytest.fixture
def fake_sections(monkeypatch):
    calls = {}

    def record(name, value):
        def fn(*args, **kwargs):
            calls[name] = (args, kwargs)
            return value
        return fn
    monkeypatch.setattr(benchmark, "run", record("templates", [TEMPLATE_ROW]))
    monkeypatch.setattr(benchmark_compiled, "run", record("hopper", _hopper_result()))
    monkeypatch.setattr(benchmark_dynamics, "run", record("dynamics", [DYNAMICS_ROW]))
    from studies.benchmarks import robot_map as benchmark_robot_map
    monkeypatch.setattr(benchmark_robot_map, "run", record("robot_map", None))
    return calls


def test_quick_bench_runs_every_section_but_the_robot_map(fake_sections, monkeypatch, capsys):
    from studies.benchmarks import scaling as benchmark_scaling
    monkeypatch.setattr(benchmark_scaling, "measure", lambda quick: {**SCALING, "quick": quick})
    assert main(["bench", "--quick", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(fake_sections) == {"templates", "hopper", "dynamics"}          # no robot map under --quick
    assert fake_sections["templates"][0] == (3,) and fake_sections["dynamics"][0] == (300,)
    assert "--quick" in out["sections"]["robot_map"]["skipped"]
    assert out["sections"]["scaling"]["result"]["quick"] is True
    assert len(out["load_before"]) == len(out["load_after"]) == 3
    text = bench.format_report(out)
    for heading in ("## Templates", "## Compiled vs CasADi VM: hopper", "## Robot dynamics per call",
                    "## Robot map + Jacobian", "## Sweep scaling"):
        assert heading in text
    assert "warm cache: 3 libraries loaded, nothing compiled" in text and "| local, 1 worker | 6 |" in text


def test_scaling_section_says_when_its_module_is_missing(fake_sections, monkeypatch):
    monkeypatch.setitem(sys.modules, "studies.benchmarks.scaling", None)   # import fails
    monkeypatch.delattr("studies.benchmarks.scaling", raising=False)
    result = bench.run(quick=True)
    assert "studies.benchmarks.scaling could not be imported" in result["sections"]["scaling"]["skipped"]
    assert "skipped: studies.benchmarks.scaling could not be imported" in bench.format_report(result)


@needs_compiler
def test_hopper_compiled_vs_vm_benchmark(tmp_path, monkeypatch):
    monkeypatch.setenv(compiled.CACHE_ENV, str(tmp_path))
    r = benchmark_compiled.run(repeat=1)
    vm, cc = r["policies"]["never"], r["policies"]["always"]
    assert cc["compiled"] and not vm["compiled"] and vm["libraries_compiled"] == 0
    assert cc["libraries_compiled"] + cc["libraries_loaded"] >= 2   # the map's stance field, the simulation
    assert abs(r["multiplier_compiled_minus_vm"]) < 1e-10
    assert abs(cc["multiplier"] - 0.79025736) < 1e-8 and cc["multiplier_abs_diff_vs_baseline"] < 1e-6
    assert all(v > 0 for v in r["compiled_over_vm"].values())
    assert "| VM |" in benchmark_compiled.format_table(r) and "| compiled |" in benchmark_compiled.format_table(r)


def test_the_robot_headline_keys(fake_sections, monkeypatch):
    # --quick: the robot sections are skipped and their headline numbers are None, not made up
    from studies.benchmarks import robot_fixed_point as benchmark_robot_fixed_point, robot_map as benchmark_robot_map
    from studies.benchmarks import scaling as benchmark_scaling
    monkeypatch.setattr(benchmark_scaling, "measure", lambda quick: {**SCALING, "quick": quick})
    quick = bench.run(quick=True)
    assert quick["robot_map"] == {"ratio_vs_scipy_fd": None, "jacobian_cost_map_evaluations": None,
                                  "jacobian_cost_map_evaluations_coulomb": None}
    assert quick["robot_fixed_point"]["seconds_warm"] is None and "skipped" in quick["sections"]["robot_fixed_point"]
    # full: the keys repeat what the sections measured
    monkeypatch.setattr(benchmark_robot_map, "run", lambda **kw: {"ratio_vs_scipy_fd": 21.5,
                                                                  "jacobian_cost_map_evaluations": 4.8})
    monkeypatch.setattr(benchmark_robot_map, "coulomb_jacobian_cost", lambda *a, **kw: {
        "jacobian_cost_map_evaluations": 6.1})
    monkeypatch.setattr(benchmark_robot_fixed_point.subprocess, "run", lambda *a, **k: type(
        "P", (), {"returncode": 0, "stdout": json.dumps({"timings_s": {"newton": 2.0}, "checks": {}}), "stderr": ""})())
    full = bench.run(quick=False)
    assert full["robot_map"] == {"ratio_vs_scipy_fd": 21.5, "jacobian_cost_map_evaluations": 4.8,
                                 "jacobian_cost_map_evaluations_coulomb": 6.1}
    rf = full["robot_fixed_point"]
    assert rf["seconds_warm"] == full["sections"]["robot_fixed_point"]["runs"][-1]["seconds"]
    assert rf["speedup_vs_reference"] == pytest.approx(benchmark_robot_fixed_point.REFERENCE_SECONDS / rf["seconds_warm"])
    assert rf["reference"]["commit"] == "a2529f4"
