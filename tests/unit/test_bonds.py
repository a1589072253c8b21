"""Parallel bonds: the contact table from TOML, capacity checks, run-time parameters.

The closed-form bond cases (tension, shear, bending, twisting, frequency, wall, formation on
contact) are verification cases, run by tests/test_verification.py.
"""

import math

import numpy as np
import pytest

import taichi_shotcrete as ts
from taichi_shotcrete import config
from taichi_shotcrete.errors import SettingError, SimulationError
from taichi_shotcrete.simulation import Simulation

MATS = [ts.Material("aggregate", 2500.0), ts.Material("mortar", 1500.0), ts.Material("wall", 2500.0)]


def test_paper_table_loads_literally():
    t = config.paper_contact_table()
    mm = t.pair(t.index("mortar"), t.index("mortar"))
    assert (mm.kn, mm.ks, mm.mu, mm.beta) == (1e3, 1e2, 0.1, 0.5)
    b = t.bond(t.index("mortar"), t.index("mortar"))
    assert (b.kn, b.ks, b.ten, b.coh, b.lam) == (2e4, 1e4, 6e4, 3e4, 0.5)
    assert t.bond(t.index("mortar"), t.index("wall")).lam == 1.0  # not printed: PFC default
    assert t.bond(t.index("aggregate"), t.index("aggregate")) is None
    assert t.bond(t.index("aggregate"), t.index("wall")) is None
    assert t.bond(t.index("aggregate"), t.index("mortar")) is not None


def test_unit_interpretation_scales():
    t = config.paper_contact_table(stiffness_unit="kN/m", strength_unit="kPa")
    mm = t.pair(t.index("mortar"), t.index("mortar"))
    b = t.bond(t.index("mortar"), t.index("mortar"))
    assert mm.kn == pytest.approx(1e6) and b.kn == pytest.approx(2e7) and b.ten == pytest.approx(6e7)
    with pytest.raises(SettingError, match="stiffness_unit"):
        config.paper_contact_table(stiffness_unit="lbf/in")


@pytest.mark.parametrize(
    "section, match",
    [
        ({"mortar_morter": {"kn": 1, "ks": 1, "mu": 0, "beta": 0}}, "did you mean 'mortar_mortar'"),
        ({"mortar_mortar": {"kn": 1, "ks": 1, "mu": 0, "beta": 0, "pb_tem": 1}}, "did you mean 'pb_ten'"),
        ({"mortar_mortar": {"ks": 1, "mu": 0, "beta": 0}}, r"contacts.mortar_mortar.kn.*required"),
        ({"mortar_mortar": {"kn": -1, "ks": 1, "mu": 0, "beta": 0}}, r"contacts.mortar_mortar.kn.*>= 0"),
        ({"mortar_mortar": {"kn": "x", "ks": 1, "mu": 0, "beta": 0}}, "a number"),
        ({"mortar_mortar": {"kn": 1, "ks": 1, "mu": 0, "beta": 0, "pb_kn": 1}}, "pb_ks"),
    ],
)
def test_table_validation(section, match):
    with pytest.raises(SettingError, match=match):
        config.contact_table({"contacts": section}, MATS)


def _pair_sim(max_bonds=4, ten=1e6):
    t = ts.MaterialTable(MATS)
    c = ts.LinearContact(kn=1e5, ks=3e4, mu=0.3, beta=0.3)
    for a, b in (
        ("mortar", "mortar"),
        ("mortar", "wall"),
        ("aggregate", "mortar"),
        ("aggregate", "aggregate"),
        ("aggregate", "wall"),
    ):
        t.set_pair(a, b, c)
    t.set_bond("mortar", "mortar", ts.ParallelBond(kn=1e10, ks=1e10, ten=ten, coh=ten))
    return t, Simulation(t, ((-0.1,) * 3, (0.1,) * 3), capacity=8, dt=2e-6, max_bonds=max_bonds)


def test_bonds_need_slots():
    t, _ = _pair_sim()
    with pytest.raises(SettingError, match="max_bonds"):
        Simulation(t, ((-0.1,) * 3, (0.1,) * 3), capacity=8, dt=2e-6)


def test_bond_capacity_overflow():
    _, sim = _pair_sim(max_bonds=1)
    r = 2.5e-3
    # particle 0 (smallest) owns the bonds with both neighbours
    sim.add_particles([[0, 0, 0]], 0.9 * r, "mortar")
    sim.add_particles([[-1.9 * r, 0, 0], [1.9 * r, 0, 0]], r, "mortar")
    with pytest.raises(SimulationError, match="max_bonds.*at least 2"):
        sim.install_bonds(-1e-3, 0.0)


def test_bond_strength_changes_at_run_time():
    """Strength is a run-time value: lowering it between trials breaks the bond, same kernels."""
    t, sim = _pair_sim(ten=1e6)
    r = 2.5e-3
    sim.add_particles([[-r, 0, 0], [r, 0, 0]], r, "mortar")
    assert sim.install_bonds(-1e-9, 1e-9) == 1
    sim.fix([0, 1])
    sim.state.v[1] = (0.01, 0, 0)
    sim.step(1000)  # u = 2e-5 m: sigma = 2e5 Pa < 1e6
    assert sim.bond_counts() == {"formed": 1, "intact": 1, "broken_tension": 0, "broken_shear": 0}
    t.set_bond("mortar", "mortar", ten=1e5)
    sim.push_parameters()
    sim.step(1)
    assert sim.bond_counts()["broken_tension"] == 1


def test_broken_bond_reforms_only_after_separation():
    _, sim = _pair_sim(ten=1e3)
    r = 2.5e-3
    sim.add_particles([[-r + 1e-6, 0, 0], [r - 1e-6, 0, 0]], r, "mortar", v=[[0.05, 0, 0], [-0.05, 0, 0]])
    sim.step(20)
    c = sim.bond_counts()
    assert c["formed"] == 1  # formed on contact, once, however many steps they touch
    sim.step(3000)
    c = sim.bond_counts()
    assert c["broken_tension"] + c["broken_shear"] == c["formed"]
    assert c["intact"] == 0


def test_bond_stiffness_enters_critical_dt():
    t, sim = _pair_sim()
    sim.add_particles([[0, 0, 0]], 2.5e-3, "mortar")
    crit, _ = sim.critical_dt()
    m = 1500 * 4 / 3 * math.pi * 2.5e-3**3
    k = 1e5 + 1e10 * math.pi * 2.5e-3**2
    f = math.sqrt(1 + 0.3**2) - 0.3
    assert crit <= f * math.sqrt(m / k) * (1 + 1e-12)
    assert np.isfinite(crit)


def test_critical_dt_pairs_each_damping_with_its_own_stiffness():
    """A stone with a stiff, lightly damped pair (stone-stone, wall: 1e7 N/m, beta 0.3) and a
    soft, heavily damped one (stone-paste: 1e6 N/m, beta 0.8): the estimate is the smaller of
    the two pairs' f(beta) sqrt(m / kn), not f(0.8) sqrt(m / 1e7), which no pair has."""
    t = ts.MaterialTable(MATS)
    stiff = ts.LinearContact(kn=1e7, ks=1e6, mu=0.3, beta=0.3)
    soft = ts.LinearContact(kn=1e6, ks=1e5, mu=0.3, beta=0.8)
    for a, b, c in (
        ("aggregate", "aggregate", stiff),
        ("aggregate", "wall", stiff),
        ("aggregate", "mortar", soft),
        ("mortar", "mortar", soft),
        ("mortar", "wall", soft),
    ):
        t.set_pair(a, b, c)
    sim = Simulation(t, ((-0.1,) * 3, (0.1,) * 3), capacity=4, dt=1e-7)
    r = 2.5e-3
    sim.add_particles([[0, 0, 0]], r, "aggregate")
    crit, who = sim.critical_dt()
    m = 2500 * 4 / 3 * math.pi * r**3

    def f(beta):
        return math.sqrt(1 + beta**2) - beta

    want = min(f(0.3) * math.sqrt(m / 1e7), f(0.8) * math.sqrt(m / 1e6))
    assert who == 0
    assert crit == pytest.approx(want, rel=1e-12)
    assert crit > 1.5 * f(0.8) * math.sqrt(m / 1e7)  # the old, mixed bound


def test_bonds_form_only_between_bondable_particles():
    """A pair meeting on contact bonds only when both particles are ``bondable`` (the gate the
    scene uses for the nozzle and for the bond_on_impact candidate): three pairs 40 mm apart,
    flags (1, 1), (0, 1), (1, 0); only the first bonds."""
    t, sim = _pair_sim(ten=1e6)
    t.set_bond("mortar", "mortar", form_on_contact=True)
    sim.push_parameters()
    r = 2.5e-3
    for y in (-0.04, 0.0, 0.04):
        sim.add_particles([[-r - 1e-5, y, 0], [r + 1e-5, y, 0]], r, "mortar", v=[[0.05, 0, 0], [-0.05, 0, 0]])
    sim.step(1)
    b = sim.state.bondable.to_numpy()
    b[:6] = [1, 1, 0, 1, 1, 0]
    sim.state.bondable.from_numpy(b)
    sim.step(200)  # they meet after ~0.1 ms
    assert sim.bond_counts()["formed"] == 1
    bd = sim.bonds()
    assert {int(bd["owner"][0]), int(bd["partner"][0])} == {0, 1}


def test_rupture_stretch_sets_the_stiffness_from_the_strength():
    bp = ts.ParallelBond(kn=2e7, ks=1e7, ten=6e4, coh=3e4, lam=0.5)
    assert bp.rupture_stretch() == pytest.approx(6e4 / 2e7)
    b2 = bp.with_rupture_stretch(5e-4)
    assert b2.kn == pytest.approx(6e4 / 5e-4) and b2.ks == pytest.approx(0.5 * b2.kn)
    assert b2.rupture_stretch() == pytest.approx(5e-4) and (b2.ten, b2.coh, b2.lam) == (6e4, 3e4, 0.5)


def test_bounds_and_formation_rules_compile_in_only_when_the_table_has_them():
    from dataclasses import replace

    from taichi_shotcrete.contact.bonds import BondStore

    t, plain = _pair_sim()
    assert not plain.bond_store.bounded and not plain.bond_store.form_rules
    assert BondStore.needs(t) == (False, False)
    bp = t.bond(t.index("mortar"), t.index("mortar"))
    t.set_bond("mortar", "mortar", replace(bp, max_gap=0.1, form_min_overlap=0.02))
    assert BondStore.needs(t) == (True, True)
    with pytest.raises(SettingError, match="bonds"):
        plain.set_materials(t)  # built without them: refused, not silently ignored
    bounded = Simulation(t, ((-0.1,) * 3, (0.1,) * 3), capacity=8, dt=2e-6, max_bonds=4)
    assert bounded.bond_store.bounded and bounded.bond_store.form_rules


def test_toml_keys_of_the_bond_bounds_and_rules(tmp_path):
    p = tmp_path / "t.toml"
    p.write_text(
        "[contacts.mortar_mortar]\nkn = 1e5\nks = 1e4\nmu = 0.3\nbeta = 0.2\npb_kn = 1e9\npb_ks = 1e9\n"
        "pb_ten = 1e5\npb_coh = 1e5\npb_max_gap = 0.2\npb_arm_at_contact = true\npb_form_min_overlap = 0.03\n"
        "pb_form_to_anchored = true\npb_yields = true\n"
    )
    t = config.contact_table(p, MATS)
    b = t.bond(t.index("mortar"), t.index("mortar"))
    assert (b.max_gap, b.arm_at_contact, b.form_min_overlap, b.form_to_anchored) == (0.2, True, 0.03, True)
    assert b.yields


def test_a_yielding_bond_needs_a_maximum_gap():
    with pytest.raises(SettingError, match="pb_max_gap"):
        ts.ParallelBond(yields=True)
    assert ts.ParallelBond(yields=True, max_gap=0.5).yields


def _yield(fn, fs, mt, mb, mcf, ten, coh, tan_phi, rbar=1e-3):
    """bond_yield on one set of forces, through a kernel; returns them capped and the stresses."""
    import taichi as ti

    from taichi_shotcrete import runtime
    from taichi_shotcrete.contact.parallel_bond import bond_geometry, bond_stresses, bond_yield

    runtime.ensure_init()
    out = ti.field(ti.f64, 6)

    @ti.kernel
    def k():
        area, inertia, polar = bond_geometry(rbar)
        f, s, t, b = bond_yield(
            fn, ti.Vector(fs), mt, ti.Vector(mb), rbar, area, inertia, polar, mcf, ten, coh, tan_phi
        )
        sigma, tau = bond_stresses(f, s, t, b, rbar, area, inertia, polar, mcf)
        out[0] = f
        out[1] = s.norm()
        out[2] = t
        out[3] = b.norm()
        out[4] = sigma
        out[5] = tau

    k()
    return out.to_numpy()


def test_bond_yield_holds_the_stresses_on_the_envelope():
    """Tension with bending is scaled to sigma = sigma_c; the moments are held at their own limits
    (also with beta = 0); the shear is held at c - s tan(phi); forces inside the envelope are
    left as they are."""
    a = math.pi * 1e-6
    ten, coh, tphi = 1e5, 5e4, 0.5
    # pulled (0.3 N = 95 kPa) and bent: sigma above ten, both scaled by one factor
    f, s, t, b, sigma, tau = _yield(-0.3, [0.0, 0.0, 0.0], 0.0, [0.0, 1e-4, 0.0], 1.0, ten, coh, tphi)
    assert sigma == pytest.approx(ten, rel=1e-9)
    k = f / -0.3
    assert 0 < k < 1 and b == pytest.approx(k * 1e-4, rel=1e-9)
    inertia, polar, rbar = math.pi * 1e-12 / 4, math.pi * 1e-12 / 2, 1e-3
    # pressed and bent: the compression stays, the moment is held at its own limit ten I / R
    f, s, t, b, sigma, tau = _yield(0.1, [0.0, 0.0, 0.0], 0.0, [0.0, 2e-4, 0.0], 1.0, ten, coh, tphi)
    assert f == 0.1 and b == pytest.approx(ten * inertia / rbar, rel=1e-9)
    # beta = 0: moments outside the stresses, still held at ten I / R and coh J / R
    f, s, t, b, sigma, tau = _yield(-0.01, [0.0, 0.0, 0.0], 1.0, [0.0, 1.0, 0.0], 0.0, ten, coh, tphi)
    assert b == pytest.approx(ten * inertia / rbar, rel=1e-9) and t == pytest.approx(coh * polar / rbar)
    assert f == -0.01  # the force inside the envelope is left
    # sheared past the envelope, pulled at half the strength: tau_c = coh - 0.5 ten tan(phi)
    f, s, t, b, sigma, tau = _yield(-0.5 * ten * a, [1.0, 0.0, 0.0], 0.0, [0.0] * 3, 0.0, ten, coh, tphi)
    assert tau == pytest.approx(coh - 0.5 * ten * tphi, rel=1e-9) and f == pytest.approx(-0.5 * ten * a)
    # inside the envelope: untouched
    f, s, t, b, sigma, tau = _yield(-0.01, [0.01, 0.0, 0.0], 0.0, [0.0] * 3, 0.0, ten, coh, tphi)
    assert (f, s) == (-0.01, pytest.approx(0.01))


def test_anchored_set_follows_the_intact_bonds():
    """refresh_anchored: a particle is anchored when intact bonds join it to a wall; the flag
    goes when the bond breaks (here: its strength set to zero at run time)."""
    from dataclasses import replace

    t = ts.MaterialTable([ts.Material("mortar", 1500.0), ts.Material("wall", 1500.0)])
    c = ts.LinearContact(kn=1e5, ks=3e4, mu=0.3, beta=0.3)
    t.set_pair("mortar", "mortar", c)
    t.set_pair("mortar", "wall", c)
    pb = ts.ParallelBond(kn=1e10, ks=1e10, ten=1e6, coh=1e6, form_to_anchored=True)
    t.set_bond("mortar", "mortar", pb)
    t.set_bond("mortar", "wall", pb)
    sim = Simulation(t, ((-0.1,) * 3, (0.1,) * 3), capacity=4, dt=1e-6, max_bonds=4)
    r = 2.5e-3
    sim.add_wall(ts.Plane((0, 0, 0), (0, 0, 1), "wall"))
    sim.add_particles([[0, 0, r], [0, 0, 3 * r], [0.05, 0, 0.05]], r, "mortar")
    assert sim.install_bonds(-1e-9, 1e-9) == 2  # wall-0 and 0-1; 2 is free
    assert sim.bond_store.refresh_anchored(3) == 2
    assert sim.state.anchored.to_numpy()[:3].tolist() == [1, 1, 0]
    t.set_bond("mortar", "mortar", replace(pb, ten=0.0, coh=0.0))
    sim.set_materials(t)
    sim.step(1)
    assert sim.bond_store.refresh_anchored(3) == 1
    assert sim.state.anchored.to_numpy()[:3].tolist() == [1, 0, 0]
