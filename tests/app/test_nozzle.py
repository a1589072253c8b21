"""The nozzle: its own friction (``nozzle_friction``) and the jet's exit velocity as measured."""

import numpy as np
import pytest

from taichi_shotcrete.errors import SettingError
from taichi_shotcrete.shotcrete import measure, preset
from taichi_shotcrete.shotcrete.contacts import scene_contact_table


def test_exit_figures_are_mass_weighted_percentiles_of_what_left():
    # three particles seen past the outlet on the +y axis, one not yet (NaN)
    snap = {
        "x": np.array([[0.01, 0.02, 0.0], [0.01, -0.01, 0.0], [0.01, 0.0, 0.03], [-0.1, 0.0, 0.0]]),
        "v": np.array([[20.0, 0.0, 0.0], [10.0, -10.0, 0.0], [5.0, 0.0, 0.0], [20.0, 0.0, 0.0]]),
        "active": np.array([1, 1, 1, 1]),
    }
    ev = measure.record_exit(np.zeros((0, 2)), np.array([True, True, True, False]), snap, 4)
    np.testing.assert_allclose(ev[:3], [[20.0, 0.0], [10.0, 10.0], [5.0, 0.0]])  # v_r = +10: outwards at -y
    assert np.isnan(ev[3]).all()
    # seen once: a later record does not overwrite the exit velocity
    snap2 = dict(snap, v=snap["v"] * 0.5)
    ev = measure.record_exit(ev, np.array([False, False, False, True]), snap2, 4)
    assert ev[0, 0] == 20.0 and ev[3, 0] == 10.0
    f = measure.exit_figures(ev, np.array([1.0, 1.0, 2.0, 4.0]))
    # by mass: 5 m/s holds 2/8, 10 m/s 5/8 (the fourth particle, 4 kg, at 10 m/s), 20 m/s 1/8
    assert f["mass_kg"] == 8.0
    assert f["speed_p10_m_s"] == 5.0 and f["speed_p50_m_s"] == 10.0 and f["speed_p90_m_s"] == 20.0
    assert f["divergence_p10_deg"] == 0.0 and f["divergence_p90_deg"] == pytest.approx(45.0)
    assert measure.exit_figures(np.full((2, 2), np.nan), np.ones(2)) is None


def test_nozzle_friction_is_the_nozzles_own_and_not_scaled():
    def mus(**s):
        t = scene_contact_table(preset("quick").with_settings({k: str(v) for k, v in s.items()}), "spray")
        return {
            (a, b): t.pair(t.index(a), t.index(b)).mu
            for a in ("mortar", "aggregate")
            for b in ("nozzle", "wall")
        }

    old = mus()
    assert old[("aggregate", "nozzle")] == old[("aggregate", "wall")] == pytest.approx(0.3)  # Table 6
    assert old[("mortar", "nozzle")] == old[("mortar", "wall")] == pytest.approx(0.1)
    assert mus(friction_scale=2.0)[("aggregate", "nozzle")] == pytest.approx(0.6)  # -1: scaled with the wall
    new = mus(nozzle_friction=0.05, friction_scale=2.0)
    assert new[("aggregate", "nozzle")] == new[("mortar", "nozzle")] == 0.05
    assert new[("aggregate", "wall")] == pytest.approx(0.6)  # the target wall keeps the scaled value
    for bad in ("-0.5", "1.5"):
        with pytest.raises(SettingError, match="nozzle_friction"):
            preset("quick").with_settings({"nozzle_friction": bad})


def test_friction_in_the_nozzle_slows_the_jet():
    """A small batch through the cone: the measured exit speed is at most the launch speed for
    most of the mass, and friction on the nozzle lowers it."""
    from taichi_shotcrete.shotcrete.scene import SprayScene

    def exit_speed(mu: float) -> dict:
        cfg = preset("quick").with_settings(
            {
                "spray_distance_m": "0.15",
                "batch_length_m": "0.02",
                "relax_cycles": "200",
                "nozzle_friction": str(mu),
            }
        )
        sc = SprayScene(cfg, seed=3)
        sc.relax()
        sc.launch()
        for _ in range(40):  # 20 ms: the batch passes the cone
            sc.sim.step(250)
            sc.track()
        return measure.exit_figures(sc.exit_v, sc.mass)

    free, rough = exit_speed(0.0), exit_speed(0.6)
    assert free["mass_kg"] > 0.5 * rough["mass_kg"] > 0
    assert free["speed_p50_m_s"] <= 20.0 * 1.05
    assert rough["speed_p50_m_s"] < free["speed_p50_m_s"] - 1.0


def test_a_ball_that_flies_back_past_the_nozzle_bounces_off_its_outside():
    """A stone that rebounded back past the outlet: beside the pipe it falls under gravity alone
    (before model revision 2 the pipe's one-sided surface pulled it in with k_n times its
    distance and shot it into the pipe at km/s); flying at the pipe's outside at 5 m/s it
    bounces off the 5 mm shell no faster; behind the back plate (a disc) it falls freely."""
    from taichi_shotcrete.shotcrete.geometry import NOZZLE_WALL_M
    from taichi_shotcrete.shotcrete.scene import SprayScene

    cfg = preset("quick").with_settings(
        {"spray_distance_m": "0.15", "batch_length_m": "0.01", "relax_cycles": "200"}
    )
    sc = SprayScene(cfg, seed=3)
    sc.relax()
    sc.launch()
    g = sc.geometry
    j = int(np.argmax(sc.phase == 1))  # a stone
    r = float(sc.r[j])
    act = np.zeros(sc.sim.state.capacity, dtype=np.int32)
    act[j] = 1
    sc.sim.state.active.from_numpy(act)  # the stone alone
    x_mid = 0.5 * (g.x_pipe + g.x_cone)
    outer = g.r_in + NOZZLE_WALL_M
    cases = {
        "beside the pipe": ((x_mid, 0.0, outer + 0.1), (0.0, 0.0, 0.0)),
        "onto the outside": ((x_mid, 0.0, outer + r + 1e-3), (0.0, 0.0, -5.0)),
        "behind the plate": ((g.x_pipe - 0.02, 0.0, 0.5 * g.r_in), (0.0, 0.0, 0.0)),
    }
    for name, (x0, v0) in cases.items():
        x = sc.sim.state.x.to_numpy()
        v = sc.sim.state.v.to_numpy()
        x[j], v[j] = x0, v0
        sc.sim.state.x.from_numpy(x)
        sc.sim.state.v.from_numpy(v)
        sc.sim.state.w.fill(0.0)
        sc.sim.rebuild[None] = 1
        dt = float(sc.sim.dt[None])
        n = int(2e-3 / dt)  # 2 ms
        sc.sim.step(n)
        s = sc.sim.state.snapshot()
        vj, xj = s["v"][j], s["x"][j]
        if name == "onto the outside":
            assert vj[2] > 0.5 and np.linalg.norm(vj) < 5.0 + 9.8 * n * dt + 1e-6, name  # damped bounce
            assert np.hypot(xj[1], xj[2]) > outer + r - 1e-3, name
        else:  # free fall
            assert vj[:2] == pytest.approx([0.0, 0.0], abs=1e-12), name
            assert vj[2] == pytest.approx(-9.8 * n * dt, rel=1e-6), name
