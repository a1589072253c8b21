"""Paste viscosity (contact/viscous.py): the Stokes drag of a contact against its closed form.

Two spheres touching (no shear spring, no friction, a negligible normal spring) that slide past
each other: the relative velocity of their surfaces at the contact point decays as exp(-c K t),
c = 3 pi eta d*, K = 1/m_A + 1/m_B + R_A^2/I_A + R_B^2/I_B, while linear and angular momentum
are kept.  A sphere sliding on a plane: the same with K = 1/m + R^2/I and d* = 2R.  The cap:
a viscosity far too large for the step stops the relative motion in one step without reversing
it.  A table that asks for viscosity from a simulation built without it is refused by name.
"""

import math

import numpy as np
import pytest

import taichi_shotcrete as ts
from taichi_shotcrete.errors import SettingError
from taichi_shotcrete.simulation import Simulation

R, RHO, DT = 5e-3, 2500.0, 1e-5
M = RHO * 4.0 / 3.0 * math.pi * R**3
INERTIA = 0.4 * M * R * R
BOX = ((-0.05, -0.05, -0.05), (0.05, 0.05, 0.05))
OVERLAP = 1e-6  # touching, with room to slide 4 um: the spring's kn * 1e-6 = 1e-9 N is negligible


def table(eta):
    t = ts.MaterialTable([ts.Material("ball", RHO), ts.Material("wall", RHO)])
    c = ts.LinearContact(kn=1e-3, ks=0.0, mu=0.0, beta=0.0, viscosity=eta)
    t.set_pair("ball", "ball", c)
    t.set_pair("ball", "wall", c)
    return t


@pytest.fixture(scope="module")
def rig():
    sim = Simulation(table(1.0), BOX, capacity=2, dt=DT, viscous=True)
    sim.add_wall(ts.Plane((0, 0, -0.02), (0, 0, 1), "wall"))
    return sim


def set_state(sim, eta, x, v):
    sim.set_materials(table(eta))
    sim.state.clear()
    sim.add_particles(x, R, "ball", v=v)
    sim.contact_loops.hist_w.fill(0.0)
    if sim.nbr is not None:
        sim.nbr.hist.fill(0.0)


def surface_slip(sim):
    """Velocity of B's surface relative to A's at the contact point (A at -x, B at +x)."""
    s = sim.state.snapshot()
    x, v, w = s["x"][:2], s["v"][:2], s["w"][:2]
    d = np.linalg.norm(x[1] - x[0])
    n = (x[1] - x[0]) / d
    arm = 0.5 * d * n  # to the middle of the overlap, as the contact loops take it
    return (v[1] + np.cross(w[1], -arm)) - (v[0] + np.cross(w[0], arm))


def momenta(sim):
    s = sim.state.snapshot()
    x, v, w = s["x"][:2], s["v"][:2], s["w"][:2]
    p = M * v.sum(0)
    L = (M * np.cross(x, v) + INERTIA * w).sum(0)
    return p, L


def test_two_spheres_sliding_past_each_other_decay_as_the_closed_form(rig):
    eta, u0 = 1.0, 1e-3
    c = 3.0 * math.pi * eta * R  # d* = 2 R R / (2 R) = R
    rate = c * (2.0 / M + 2.0 * R * R / INERTIA)
    x = [[-R + 0.5 * OVERLAP, 0, 0], [R - 0.5 * OVERLAP, 0, 0]]
    set_state(rig, eta, x, [[0, 0, 0], [0, u0, 0]])
    p0, L0 = momenta(rig)
    t, slips = 0.0, []
    for _ in range(16):
        rig.step(100)
        t += 100 * DT
        slips.append((t, surface_slip(rig)))
    for t, s in slips:
        assert s[1] == pytest.approx(u0 * math.exp(-rate * t), rel=0.01)  # the decay, 0.25-4 time constants
        assert abs(s[0]) < 1e-3 * u0 and abs(s[2]) < 1e-12  # across: the geometry only (B has moved on)
    assert 1.0 / rate < slips[-1][0] / 3  # the check spans more than three time constants
    p1, L1 = momenta(rig)
    assert np.abs(p1 - p0).max() < 1e-12 * M * u0 / 1e-3 + 1e-15
    assert np.abs(L1 - L0).max() < 1e-6 * M * u0 * R


def test_a_sphere_sliding_on_the_plane_decays_as_the_closed_form(rig):
    eta, u0 = 1.0, 1e-3
    c = 3.0 * math.pi * eta * 2.0 * R
    rate = c * (1.0 / M + R * R / INERTIA)
    set_state(rig, eta, [[0.0, 0.0, -0.02 + R - OVERLAP]], [[u0, 0.0, 0.0]])
    t = 0.0
    for _ in range(8):
        rig.step(50)
        t += 50 * DT
        s = rig.state.snapshot()
        slip = s["v"][0, 0] - s["w"][0, 1] * R  # the contact point's velocity (the plane at rest)
        assert slip == pytest.approx(u0 * math.exp(-rate * t), rel=0.01)


def test_a_viscosity_too_large_for_the_step_stops_the_slip_without_reversing_it(rig):
    """The time-step bound refuses such a viscosity where the simulation is prepared with it
    (checks.critical_dt); a table changed later, as at run time, still meets the per-pair cap."""
    x = [[-R + 0.5 * OVERLAP, 0, 0], [R - 0.5 * OVERLAP, 0, 0]]
    set_state(rig, 1.0, x, [[0, 0, 0], [0, 0, 0]])
    rig.prepare()  # with 1 Pa s: the step is allowed (whichever test runs first on this rig)
    set_state(rig, 1e6, x, [[0, 0, 0], [0, 1e-3, 0]])
    rig.step(1)
    # u0 = 1e-3 stopped in one step and not reversed (to round-off, 1e-11 of u0)
    assert -1e-14 <= surface_slip(rig)[1] < 1e-12
    rig.step(20)
    assert abs(surface_slip(rig)[1]) < 1e-12


def test_viscosity_needs_the_term_compiled_in_and_a_valid_value():
    sim = Simulation(table(0.0), BOX, capacity=2, dt=DT)
    assert not sim.viscous
    with pytest.raises(SettingError, match="viscosity"):
        sim.set_materials(table(1.0))
    with pytest.raises(SettingError, match="viscosity"):
        ts.LinearContact(viscosity=-1.0)
    assert Simulation(table(1.0), BOX, capacity=2, dt=DT).viscous  # compiled in when the table has it


def test_the_time_step_bound_holds_the_paste_drag_on_the_spin(rig):
    """critical_dt with viscosity: the elastic bound, or I / (N c R^2) with c = 3 pi eta R
    and N = checks.VISCOUS_LINKS, whichever is smaller (checks.critical_dt's docstring)."""
    from taichi_shotcrete.checks import VISCOUS_LINKS

    x = [[-R + 0.5 * OVERLAP, 0, 0], [R - 0.5 * OVERLAP, 0, 0]]
    set_state(rig, 0.0, x, [[0, 0, 0], [0, 0, 0]])
    elastic = rig.critical_dt()[0]
    assert elastic == pytest.approx(math.sqrt(M / 1e-3), rel=1e-12)  # kn = 1e-3 N/m, no shear spring
    for eta in (1.0, 1e3):
        set_state(rig, eta, x, [[0, 0, 0], [0, 0, 0]])
        viscous = INERTIA / (VISCOUS_LINKS * 3.0 * math.pi * eta * R * R * R)
        assert rig.critical_dt()[0] == pytest.approx(min(elastic, viscous), rel=1e-12)
    assert viscous < elastic  # the second one is the viscous bound
