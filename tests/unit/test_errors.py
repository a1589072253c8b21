"""Bad settings give a clear error naming the setting, before any step."""

import numpy as np
import pytest

import taichi_shotcrete as ts
from taichi_shotcrete.errors import SettingError, SimulationError
from taichi_shotcrete.simulation import Simulation


def table():
    t = ts.MaterialTable([ts.Material("ball", 1500.0), ts.Material("wall", 1500.0)])
    t.set_pair("ball", "ball", ts.LinearContact(kn=1e5, ks=2e4, mu=0.3, beta=0.2))
    t.set_pair("ball", "wall", ts.LinearContact(kn=1e5, ks=2e4, mu=0.3, beta=0.2))
    return t


BOX = ((-0.1, -0.1, -0.1), (0.1, 0.1, 0.1))


def test_negative_radius():
    sim = Simulation(table(), BOX, capacity=4, dt=1e-6)
    with pytest.raises(SettingError, match="radius"):
        sim.add_particles([[0, 0, 0]], -1e-3, "ball")


def test_zero_capacity():
    with pytest.raises(SettingError, match="capacity"):
        Simulation(table(), BOX, capacity=0, dt=1e-6)


def test_capacity_overflow():
    sim = Simulation(table(), BOX, capacity=2, dt=1e-6)
    with pytest.raises(SettingError, match="capacity.*at least 3"):
        sim.add_particles(np.zeros((3, 3)), 1e-3, "ball")


def test_unknown_material():
    sim = Simulation(table(), BOX, capacity=4, dt=1e-6)
    with pytest.raises(SettingError, match="did you mean 'ball'"):
        sim.add_particles([[0, 0, 0]], 1e-3, "bal")


def test_unknown_contact_key():
    with pytest.raises(SettingError, match="did you mean 'mu'"):
        table().set_pair("ball", "ball", mu_=0.2)


def test_dt_above_critical():
    sim = Simulation(table(), BOX, capacity=4, dt=1e-3)
    sim.add_particles([[0, 0, 0]], 2.5e-3, "ball")
    with pytest.raises(SettingError, match=r"'dt'.*critical time step"):
        sim.step(1)
    assert sim.steps == 0


def test_missing_pair():
    t = ts.MaterialTable([ts.Material("a"), ts.Material("b")])
    t.set_pair("a", "a", ts.LinearContact())
    sim = Simulation(t, BOX, capacity=4, dt=1e-7)
    sim.add_particles([[0, 0, 0]], 1e-3, "a")
    sim.add_particles([[0.01, 0, 0]], 1e-3, "b")
    with pytest.raises(SettingError, match="contacts.a_b"):
        sim.step(1)


def test_bad_domain_and_dt():
    with pytest.raises(SettingError, match="domain"):
        Simulation(table(), ((0, 0, 0), (0, 1, 1)), capacity=4, dt=1e-6)
    with pytest.raises(SettingError, match="'dt'"):
        Simulation(table(), BOX, capacity=4, dt=-1.0)


def test_bad_material_values():
    with pytest.raises(SettingError, match="density"):
        ts.Material("x", density=-1)
    with pytest.raises(SettingError, match="local_damping"):
        ts.Material("x", local_damping=1.5)
    with pytest.raises(SettingError, match="beta"):
        ts.LinearContact(beta=1.2)
    with pytest.raises(SettingError, match="kn"):
        ts.LinearContact(kn=-5)


def test_neighbor_overflow_names_setting():
    sim = Simulation(table(), BOX, capacity=30, dt=1e-6, max_neighbors=2)
    g = np.stack(np.meshgrid(*[np.arange(3)] * 3, indexing="ij"), -1).reshape(-1, 3) * 5.5e-3
    sim.add_particles(g, 2.5e-3, "ball")
    with pytest.raises(SimulationError, match="max_neighbors.*at least"):
        sim.step(1)


def test_nan_is_caught():
    sim = Simulation(table(), BOX, capacity=4, dt=1e-6, check_every=1)
    sim.add_particles([[0, 0, 0]], 2.5e-3, "ball")
    sim.step(1)
    sim.state.v[0] = (float("nan"), 0.0, 0.0)
    with pytest.raises(SimulationError, match="particle 0.*non-finite"):
        sim.step(1)


def test_removed_particles_are_counted():
    sim = Simulation(table(), BOX, capacity=4, dt=1e-6)
    sim.add_particles([[0.0999, 0, 0], [0, 0, 0]], 1e-3, "ball", v=[[10, 0, 0], [0, 0, 0]])
    m = sim.state.m.to_numpy()[0]
    sim.step(20)
    assert sim.removed_count == 1
    assert sim.removed_mass == pytest.approx(m, rel=1e-12)
    assert sim.state.active.to_numpy()[:2].tolist() == [0, 1]


def test_runtime_reinit_refused():
    from taichi_shotcrete import runtime

    with pytest.raises(SettingError, match="only once"):
        runtime.init(precision="f32")
    with pytest.raises(SettingError, match="arch"):
        runtime.init(arch="tpu")


def test_a_time_step_past_a_particles_stability_limit_is_refused_while_running():
    """Three balls in a row, overlapping: the middle one has two contacts, so its limit
    2 sqrt(m / (2 kn)) is the tightest; a dt just past it raises naming that particle."""
    sim = Simulation(table(), BOX, capacity=3, dt=1e-6)
    r = 0.01
    sim.add_particles([[-0.019, 0, 0], [0, 0, 0], [0.019, 0, 0]], r, "ball")
    sim.step(1)
    sim.checks.check(1, 0.0, 1e-9)  # fills each particle's total stiffness
    assert float(sim.checks.ksum[0]) == pytest.approx(float(sim.checks.ksum[1]) / 2, rel=1e-12)
    kn = float(sim.checks.ksum[0])
    lim = 2.0 * np.sqrt(float(sim.state.m[1]) / (2 * kn))
    sim.checks.check(1, 0.0, lim * (1 - 1e-6))  # inside: passes
    with pytest.raises(SimulationError, match=f"'dt'.*stability limit {lim:.4g} s of particle 1 against"):
        sim.checks.check(1, 0.0, lim * (1 + 1e-6))
