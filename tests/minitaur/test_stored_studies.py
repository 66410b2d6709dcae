"""The shipped robot studies that are cheap to recompute, recomputed in the default suite (the
others, a robot orbit each, are in test_minitaur_studies.py, slow)."""
import json
from pathlib import Path


def test_a_cycle_of_the_shipped_limit_cycle_study_recomputed():
    """``paper_figures/stored/cycles.json`` (the robot's analogue of the mocap limit cycles): its
    k_st = 5.5 run from the start pose simulated again, all 20 hops, sampled as the study samples
    it: the same times, CoM heights, vertical velocities and marker heights, to the stored
    resolution (1e-6 s, m, m/s; 1.5e-6 allows a last-digit rounding flip). About 10 s: the
    pinned robot's simulation in CasADi's VM."""
    import casadi as ca
    import numpy as np

    from robots.minitaur.hybrid import hybrid_of
    from robots.registry import get_model
    from stability import simulate
    from studies.jobs.paper_data import CONTACT, VERTICAL, _com_series

    stored = json.loads((Path(__file__).resolve().parents[2] / "paper_figures" / "stored" / "cycles.json").read_text())
    old = next(c for c in stored["cycles"] if c["kst"] == 5.5)
    assert old["start"] == "start pose (the paper's trial)"
    model = get_model("minitaur", gait=VERTICAL, calibration="voltage", contact=CONTACT)
    params = model.resolve({"kst": 5.5})
    p, sec = model.vector(params), model.section
    zs, ps = ca.SX.sym("z", sec.nz), ca.SX.sym("p", model.system.np)
    x0 = np.asarray(ca.Function("lift", [zs, ps], [sec.lift(zs, ps)])(model.start_point(params), p)).reshape(-1)
    hops = old["hops"]
    traj = simulate(model.system, x0, p, sec.mode, t_max=model.max_period * hops, stop_at=(sec.mode, sec.guard),
                    stop_count=hops, start_guard=sec.guard, dense_points=25)
    assert traj.status == "stopped"
    now = _com_series(hybrid_of(model), traj, p)
    n = len(now["t"])
    assert n == len(old["t"])
    for key in ("t", "com_height", "com_vertical_velocity", "marker_height"):
        np.testing.assert_allclose(now[key], old[key], rtol=0, atol=1.5e-6, err_msg=key)
