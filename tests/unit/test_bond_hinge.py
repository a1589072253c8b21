"""A bond that is a hinge (``contact/parallel_bond.py`` "Hinge") against the closed forms.

Two equal spheres touching at the origin, joined by a bond, with no contact forces that
could act on spins (no shear spring, no friction), spun in opposite senses about z so
that their surfaces roll on each other at the bond's point (no slip there: the bond's and
the contact's shear see nothing): a bond that resists turning bends by theta = theta_B -
theta_A with I theta'' = -2 k̄n Ī theta, so B's spin is -w0 cos(Omega t) with Omega^2 =
2 k̄n Ī / I; a hinge leaves both spins at +-w0 and its moments at zero.  Twisted about
the line of centres, the resisting bond oscillates with Omega_t^2 = 2 k̄s J̄ / I, the hinge
not at all.  The forces the hinge does carry (normal and shear) are those of the bond
that resists turning: pulled apart, both hold the same force.
"""

import math

import numpy as np
import pytest

import taichi_shotcrete as ts
from taichi_shotcrete.simulation import Simulation

R, RHO, DT = 5e-3, 2500.0, 1e-6
M = RHO * 4.0 / 3.0 * math.pi * R**3
INERTIA = 0.4 * M * R * R
BOX = ((-0.05, -0.05, -0.05), (0.05, 0.05, 0.05))
KN_BAR = 1e9  # [Pa/m]
RBAR = R  # lambda 1
I_BAR = 0.25 * math.pi * RBAR**4
J_BAR = 2.0 * I_BAR


def rig(hinge: bool, w_a, w_b, v_b=(0.0, 0.0, 0.0)):
    t = ts.MaterialTable([ts.Material("ball", RHO)])
    t.set_pair("ball", "ball", ts.LinearContact(kn=1e3, ks=0.0, mu=0.0, beta=0.0))
    t.set_bond("ball", "ball", ts.ParallelBond(kn=KN_BAR, ks=KN_BAR, ten=1e12, coh=1e12, hinge=hinge))
    sim = Simulation(t, BOX, capacity=2, dt=DT, max_bonds=2)
    sim.add_particles([[-R, 0, 0], [R, 0, 0]], R, "ball", v=[[0, 0, 0], list(v_b)], w=[list(w_a), list(w_b)])
    assert sim.install_bonds(-1e-9, 1e-9) == 1
    return sim


def test_a_hinge_carries_no_moment_and_the_same_forces():
    """Both rigs bent about z and twisted about x at once (the two are independent while the
    line of centres stays put), B also pulled away at 1 mm/s (its gap grows by under 1 um)."""
    w0, u = 10.0, 1e-3
    omega_b = math.sqrt(2.0 * KN_BAR * I_BAR / INERTIA)
    omega_t = math.sqrt(2.0 * KN_BAR * J_BAR / INERTIA)
    steps = max(1, int(0.05 * (2 * math.pi / omega_b) / DT))  # 20 looks over a bending period
    fn = {}
    for hinge in (False, True):
        sim = rig(hinge, (w0, 0, w0), (-w0, 0, -w0), v_b=(u, 0, 0))
        for k in range(1, 21):
            sim.step(steps)
            t = k * steps * DT
            w = sim.state.snapshot()["w"][:2]
            bend = -w0 if hinge else -w0 * math.cos(omega_b * t)
            twist = -w0 if hinge else -w0 * math.cos(omega_t * t)
            assert w[1, 2] == pytest.approx(bend, abs=0.01 * w0), (hinge, t)
            assert w[1, 0] == pytest.approx(twist, abs=0.01 * w0), (hinge, t)
            assert np.abs(w.sum(0)).max() < 1e-9 * w0  # angular momentum kept
        mb = np.abs(sim.bond_store.mb.to_numpy()).max()  # the one bond's slot, whichever owns it
        mt = np.abs(sim.bond_store.mt.to_numpy()).max()
        if hinge:
            assert mb == 0.0 and mt == 0.0
        else:
            assert mb > 0.0 and mt > 0.0
        fn[hinge] = float(sim.bond_store.fn.to_numpy().sum())
    # the pull: the same normal force in both (tension), to round-off
    assert fn[True] < 0.0 and fn[True] == pytest.approx(fn[False], rel=1e-9)
