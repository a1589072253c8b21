"""A maturing bond (``contact/bonds.py`` "Maturing", ``ParallelBond.mature_s``) against the closed forms.

Two mortar balls touching, bonded as they touch by a yielding bond whose strengths grow over
T, the partner pulled away at a speed u whose elastic load per step, k̄n Ā u dt, exceeds the
strength's growth per step, σ̄c Ā dt / T: the bond is then held on its envelope every step, so
its pull is σ̄c Ā min(1, t / T) exactly, t = n dt after n updates.  A bond installed at launch
(PFC ``bond gap``) holds its full strength at once: min(k̄n Ā u t, σ̄c Ā).  A sleeper's bond
grows while it sleeps.  A maturing bond that does not yield is refused, naming the setting.
"""

import math
from dataclasses import replace

import numpy as np
import pytest

import taichi_shotcrete as ts
from taichi_shotcrete.errors import SettingError
from taichi_shotcrete.shotcrete import preset
from taichi_shotcrete.simulation import Simulation
from taichi_shotcrete.walls import Plane

R, RHO, DT = 5e-3, 2100.0, 1e-6
TEN = 2e5  # [Pa]
T_MATURE = 1e-3  # [s]
STRETCH = 0.1 * R  # elastic stretch sigma_c / k̄n [m]
U = 2.0  # [m/s]: k̄n u = sigma_c u / STRETCH = 4 sigma_c / T, above sigma_c / T
BOX = ((-0.1, -0.1, -0.1), (0.1, 0.1, 0.1))
AREA = math.pi * R**2


def table(mature_s: float, sleep_wall: bool = False):
    t = ts.MaterialTable([ts.Material("mortar", RHO), ts.Material("wall", RHO)])
    c = ts.LinearContact(kn=1e2, ks=0.0, mu=0.0, beta=0.0)
    bp = ts.ParallelBond(kn=1.0, ks=1.0, ten=TEN, coh=TEN).with_rupture_stretch(STRETCH)
    bp = replace(bp, max_gap=10.0, arm_at_contact=True, yields=True, mature_s=mature_s)
    for a, b in (("mortar", "mortar"), ("mortar", "wall")):
        t.set_pair(a, b, c)
        t.set_bond(a, b, bp)
    return t


def pulled(mature_s: float, install: bool):
    """The pair touching (0.1 um overlap) and the partner pulled along +x at U; (n, -F̄n) after each step."""
    sim = Simulation(table(mature_s), BOX, capacity=2, dt=DT, max_bonds=2)
    x1 = 2 * R - 1e-7
    sim.add_particles([[0, 0, 0], [x1, 0, 0]], R, "mortar")
    if install:
        assert sim.install_bonds(-1e-6, 1e-9) == 1
    sim.fix(range(2))
    sim.state.v[1] = (U, 0.0, 0.0)
    out = []
    for n in range(1, int(2.0 * T_MATURE / DT)):
        sim.step(1)
        out.append((n, -float(sim.bond_store.fn[0, 0])))
        assert int(sim.bond_store.status[0, 0]) == 1
    assert sim.bond_counts()["formed"] == 1
    return sim, np.array(out)


def test_a_maturing_bond_holds_a_share_of_its_strength_that_grows_with_its_age():
    sim, tr = pulled(T_MATURE, install=False)
    fc = TEN * AREA
    expected = fc * np.minimum(1.0, tr[:, 0] * DT / T_MATURE)
    assert np.max(np.abs(tr[:, 1] - expected)) / fc < 1e-9
    assert float(sim.bond_store.grown[0, 0]) == 1.0
    # half-way through its growth it held half its strength
    half = int(0.5 * T_MATURE / DT) - 1
    assert tr[half, 1] == pytest.approx(0.5 * fc, rel=1e-9)
    assert "grown" in sim.bonds()


def test_an_installed_bond_is_grown_and_a_bond_without_maturing_is_full_at_once():
    fc = TEN * AREA
    kna = TEN / STRETCH * AREA
    for mature_s, install in ((T_MATURE, True), (0.0, False)):
        _, tr = pulled(mature_s, install)
        # the pull is set by the gap at the start of each update: the first update sees u dt
        # (installed: plus the 0.1 um overlap it was installed at, taken as its rest length)
        elastic = kna * U * DT * tr[:, 0]
        expected = np.minimum(elastic, fc)
        assert np.max(np.abs(tr[:, 1] - expected)) / fc < 1e-6, (mature_s, install)
        assert tr[-1, 1] == pytest.approx(fc, rel=1e-12)


def test_a_sleepers_bond_grows_while_it_sleeps():
    """A ball bonded onto a floor as it touches, put to sleep at once: its bond keeps growing."""
    sim = Simulation(table(T_MATURE), BOX, capacity=1, dt=DT, max_bonds=2, sleep=True)
    sim.add_wall(Plane((0, 0, 0), (0, 0, 1), "wall"))
    sim.add_particles([[0, 0, R - 1e-7]], R, "mortar")
    sim.fix(range(1))
    sim.step(1)
    assert int(sim.bond_store.n_used[0]) == 1
    g1 = float(sim.bond_store.grown[0, 0])
    assert g1 == pytest.approx(DT / T_MATURE, rel=1e-12)
    assert sim.put_to_sleep([0]) == 1
    sim.step(99)
    assert int(sim.state.asleep[0]) == 1
    assert float(sim.bond_store.grown[0, 0]) == pytest.approx(100 * DT / T_MATURE, rel=1e-9)


def test_a_simulation_built_without_maturing_bonds_refuses_them():
    sim = Simulation(table(0.0), BOX, capacity=2, dt=DT, max_bonds=2)
    assert not sim.bond_store.maturing
    with pytest.raises(SettingError, match="pb_mature_s"):
        sim.set_materials(table(T_MATURE))


def test_a_maturing_bond_must_yield():
    with pytest.raises(SettingError, match="pb_mature_s"):
        ts.ParallelBond(mature_s=1e-3)
    with pytest.raises(SettingError, match="bond_mature_ms"):
        preset("quick").with_settings({"bond_mature_ms": "5"})
    with pytest.raises(SettingError, match="bond_mature_ms"):
        preset("quick").with_settings({"bond_mature_ms": "-1"})
    cfg = preset("quick").with_settings({"bond_yield": "true", "bond_max_gap": "1", "bond_mature_ms": "5"})
    assert cfg.bond_mature_ms == 5.0
