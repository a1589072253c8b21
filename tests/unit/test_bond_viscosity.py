"""The paste's viscosity across a bond (``contact/viscous.py`` "Across a bond") against its
closed form.

Two spheres a tenth of a radius apart, joined by a bond that carries no force worth the name
(a yielding bond of 1 nPa strength on a 1 Pa/m spring), their contact without viscosity:
moving apart along the line of centres, their opening rate decays as exp(-c K t) with
c = 3 pi eta d*, d* = R and K = 2/M; sliding past each other, the relative velocity of the
bond's ends decays with K = 2/M + (R^2 + (R + gap)^2)/I.  Linear momentum is
kept.  (With ``arm_at_contact`` the bond's point is A's surface: A's arm is R, B's R + gap.)
Pressed into contact, the bond's drag is off (the contact's own viscosity would act),
and without viscosity the pieces coast.
"""

import math

import numpy as np
import pytest

import taichi_shotcrete as ts
from taichi_shotcrete.simulation import Simulation

R, RHO, DT = 5e-3, 2500.0, 1e-5
M = RHO * 4.0 / 3.0 * math.pi * R**3
INERTIA = 0.4 * M * R * R
BOX = ((-0.05, -0.05, -0.05), (0.05, 0.05, 0.05))
GAP = 0.1 * R


def table(eta):
    t = ts.MaterialTable([ts.Material("ball", RHO)])
    t.set_pair("ball", "ball", ts.LinearContact(kn=1e-3, ks=0.0, mu=0.0, beta=0.0))
    bond = ts.ParallelBond(
        kn=1.0, ks=1.0, ten=1e-9, coh=1e-9, yields=True, max_gap=5.0, arm_at_contact=True, viscosity=eta
    )
    t.set_bond("ball", "ball", bond)
    return t


def rig(eta, gap, v):
    sim = Simulation(table(eta), BOX, capacity=2, dt=DT, max_bonds=2)
    h = R + 0.5 * gap
    sim.add_particles([[-h, 0, 0], [h, 0, 0]], R, "ball", v=v)
    assert sim.install_bonds(min(gap, 0.0) - 1e-9, max(gap, 0.0) + 1e-9) == 1
    return sim


def run(sim, chunks=16, steps=100):
    """(t, velocities, spins) after each chunk."""
    out, t = [], 0.0
    for _ in range(chunks):
        sim.step(steps)
        t += steps * DT
        s = sim.state.snapshot()
        out.append((t, s["v"][:2].copy(), s["w"][:2].copy()))
    return out


def test_pieces_moving_apart_across_a_viscous_bond_decay_as_the_closed_form():
    eta, u0 = 1.0, 1e-3
    rate = 3.0 * math.pi * eta * R * 2.0 / M
    sim = rig(eta, GAP, [[-0.5 * u0, 0, 0], [0.5 * u0, 0, 0]])
    rows = run(sim)
    for t, v, _ in rows:
        assert v[1, 0] - v[0, 0] == pytest.approx(u0 * math.exp(-rate * t), rel=0.01)
        assert np.abs(M * v.sum(0)).max() < 1e-12 * M * u0  # momentum kept
    assert 1.0 / rate < rows[-1][0]  # over more than a time constant
    assert sim.bond_counts()["intact"] == 1


def test_pieces_sliding_past_each_other_across_a_viscous_bond_decay_as_the_closed_form():
    eta, u0 = 1.0, 1e-3
    rate = 3.0 * math.pi * eta * R * (2.0 / M + (R * R + (R + GAP) ** 2) / INERTIA)
    sim = rig(eta, GAP, [[0, 0, 0], [0, u0, 0]])
    for t, v, w in run(sim):
        n = np.array([1.0, 0.0, 0.0])  # B has moved 1e-5 m sideways of 10.5 mm: n is x to 1e-3
        slip = (v[1] + np.cross(w[1], -(R + GAP) * n)) - (v[0] + np.cross(w[0], R * n))
        assert slip[1] == pytest.approx(u0 * math.exp(-rate * t), rel=0.01)


@pytest.mark.parametrize("eta, gap", [(0.0, GAP), (1.0, -0.01 * R)])
def test_no_drag_across_a_bond_without_viscosity_or_in_contact(eta, gap):
    """Without viscosity the pieces coast; in contact (1 % of R overlap, the contact's spring
    1e-3 N/m) the bond's drag is off and nothing decays."""
    u0 = 1e-3
    sim = rig(eta, gap, [[0, 0, 0], [0, u0, 0]])
    t, v, w = run(sim, chunks=4)[-1]
    assert v[1, 1] - v[0, 1] == pytest.approx(u0, rel=1e-6) and np.abs(w).max() < 1e-6


def test_bond_viscosity_is_a_checked_value_and_scene_setting():
    from taichi_shotcrete.errors import SettingError
    from taichi_shotcrete.shotcrete import preset
    from taichi_shotcrete.shotcrete.contacts import scene_contact_table

    with pytest.raises(SettingError, match="pb_viscosity"):
        ts.ParallelBond(viscosity=-1.0)
    with pytest.raises(SettingError, match="paste_viscosity_pa_s"):
        preset("quick").with_settings({"bond_viscosity": "true"})
    c = preset("quick").with_settings({"bond_viscosity": "true", "paste_viscosity_pa_s": "30"})
    t = scene_contact_table(c, "spray")
    for a, b in (("mortar", "mortar"), ("aggregate", "mortar"), ("mortar", "wall")):
        assert t.bond(t.index(a), t.index(b)).viscosity == 30.0
    assert t.bond(t.index("mortar"), t.index("mortar")).viscosity == 30.0
    plain = scene_contact_table(preset("quick"), "spray")
    assert plain.bond(plain.index("mortar"), plain.index("mortar")).viscosity == 0.0
