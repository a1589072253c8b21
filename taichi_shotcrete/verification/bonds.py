"""Verification cases of the linear parallel bond: breaking in tension, shear, shear under
compression, bending and twisting at the analytic load, the bonded pair's frequency, the
particle-wall bond, bonds formed on contact."""

from __future__ import annotations

import math

import numpy as np

from ..materials import LinearContact, Material, MaterialTable
from ..walls import Plane
from .common import KN, RHO, CaseResult, R, _result, _sim

# ---------------------------------------------------------------- parallel bonds
KB = 1e10  # bond stiffness [Pa/m]


TEN = 1e6  # tensile strength [Pa]


COH = 1e6  # cohesion [Pa]


def _bond_table(
    fa_deg: float = 0.0,
    kn_contact: float = KN,
    local_damping: float = 0.0,
    ten: float = TEN,
    coh: float = COH,
):
    from ..materials import ParallelBond

    mats = [Material("mortar", RHO, local_damping), Material("wall", RHO), Material("aggregate", 2500.0)]
    t = MaterialTable(mats)
    c = LinearContact(kn=kn_contact, ks=kn_contact * 2 / 7, mu=0.3, beta=0.3)
    for a, b in (
        ("mortar", "mortar"),
        ("mortar", "wall"),
        ("aggregate", "aggregate"),
        ("aggregate", "wall"),
        ("aggregate", "mortar"),
    ):
        t.set_pair(a, b, c)
    pb = ParallelBond(kn=KB, ks=KB, ten=ten, coh=coh, fa_deg=fa_deg, lam=1.0, mcf=1.0)
    t.set_bond("mortar", "mortar", pb)
    t.set_bond("mortar", "wall", pb)
    return t


def _bonded_pair(dt: float = 2e-6, fa_deg: float = 0.0, gap: float = 0.0):
    sim = _sim(_bond_table(fa_deg), capacity=4, dt=dt, max_bonds=4)
    sim.add_particles([[-R - gap / 2, 0, 0], [R + gap / 2, 0, 0]], R, "mortar")
    made = sim.install_bonds(gap - 1e-9, gap + 1e-9)
    assert made == 1, made
    return sim


def _load_until_break(sim, max_steps: int):
    """Step until the bond breaks; returns the last intact bond record and steps taken."""
    last = None
    for k in range(max_steps):
        if int(sim.bond_store.status[0, 0]) != 1:  # particle 0 owns the pair's only bond
            return last, k
        last = {
            "fn": float(sim.bond_store.fn[0, 0]),
            "fs": np.array(sim.bond_store.fs[0, 0].to_numpy()),
            "mt": float(sim.bond_store.mt[0, 0]),
            "mb": np.array(sim.bond_store.mb[0, 0].to_numpy()),
        }
        sim.step(1)
    return last, max_steps


def case_bond_tension() -> CaseResult:
    """Bonded pair pulled apart at constant speed: F̄n = -k̄n Ā u, breaks at σ̄c Ā."""
    sim = _bonded_pair()
    udot, dt = 0.01, 2e-6
    sim.fix([0, 1])
    sim.state.v[1] = (udot, 0.0, 0.0)
    area = math.pi * R**2
    half = int(0.5 * TEN / KB / (udot * dt))
    sim.step(half)
    fn = float(sim.bonds()["fn"][0])
    elastic_err = abs(fn - (-KB * area * udot * dt * half)) / (KB * area * udot * dt * half)
    last, _ = _load_until_break(sim, 4 * half)
    peak = -float(last["fn"])
    step_inc = KB * area * udot * dt
    c = sim.bond_counts()
    res = _result(
        "bond_tension",
        peak,
        TEN * area,
        step_inc / (TEN * area),
        "bonded pair pulled apart: tensile force at break vs sigma_c A [N] (tolerance: one step's increment)",
        elastic_rel_error=elastic_err,
        counts=c,
    )
    res.passed = res.passed and elastic_err < 1e-6 and c["broken_tension"] == 1
    return res


def case_bond_shear() -> CaseResult:
    """Bonded pair sheared: breaks when |F̄s|/Ā reaches c̄ (phi = 0)."""
    sim = _bonded_pair()
    udot, dt = 0.01, 2e-6
    sim.fix([0, 1])
    sim.state.v[1] = (0.0, udot, 0.0)
    area = math.pi * R**2
    half = int(0.5 * COH / KB / (udot * dt))
    sim.step(half)
    fs = float(np.linalg.norm(sim.bonds()["fs"][0]))
    elastic_err = abs(fs - KB * area * udot * dt * half) / (KB * area * udot * dt * half)
    last, _ = _load_until_break(sim, 4 * half)
    tau = float(np.linalg.norm(last["fs"])) / area
    c = sim.bond_counts()
    res = _result(
        "bond_shear",
        tau,
        COH,
        0.01,
        "bonded pair sheared: shear stress at break vs cohesion [Pa]",
        elastic_rel_error=elastic_err,
        counts=c,
    )
    res.passed = res.passed and elastic_err < 1e-3 and c["broken_shear"] == 1
    return res


def case_bond_shear_compressed() -> CaseResult:
    """Under compression the shear strength rises: tau_c = c - sigma tan(phi), sigma < 0."""
    fa = 30.0
    sim = _bonded_pair(fa_deg=fa)
    dt, udot = 2e-6, 0.01
    sim.fix([0, 1])
    sim.state.v[1] = (-udot, 0.0, 0.0)  # press by 5e-5 m
    sim.step(int(5e-5 / (udot * dt)))
    sim.state.v[1] = (0.0, udot, 0.0)
    area = math.pi * R**2
    last, _ = _load_until_break(sim, 200000)
    tau = float(np.linalg.norm(last["fs"])) / area
    sigma = -float(last["fn"]) / area  # tension positive: negative here
    expected = COH - sigma * math.tan(math.radians(fa))
    c = sim.bond_counts()
    res = _result(
        "bond_shear_compressed",
        tau,
        expected,
        0.01,
        "bonded pair pressed then sheared (phi = 30 deg): shear stress at break vs c - sigma tan(phi) [Pa]",
        sigma=sigma,
        counts=c,
    )
    res.passed = res.passed and sigma < -0.2 * COH and c["broken_shear"] == 1
    return res


def case_bond_bend() -> CaseResult:
    """Opposite spins about an axis normal to the bond: M̄b = k̄n Ī θ; breaks when
    |M̄b| R̄ / Ī reaches σ̄c."""
    sim = _bonded_pair()
    om = 1.0
    sim.fix([0, 1])
    sim.state.w[0] = (0.0, 0.0, om)
    sim.state.w[1] = (0.0, 0.0, -om)
    inertia = math.pi * R**4 / 4
    dt = 2e-6
    half = int(0.5 * TEN / (KB * R) / (2 * om * dt))
    sim.step(half)
    mb = float(np.linalg.norm(sim.bonds()["mb"][0]))
    elastic_err = abs(mb - KB * inertia * 2 * om * dt * half) / (KB * inertia * 2 * om * dt * half)
    last, _ = _load_until_break(sim, 4 * half)
    mb_break = float(np.linalg.norm(last["mb"]))
    c = sim.bond_counts()
    res = _result(
        "bond_bend",
        mb_break,
        TEN * inertia / R,
        0.001,
        "bonded pair bent: bending moment at break vs sigma_c I / R [N m]",
        elastic_rel_error=elastic_err,
        counts=c,
    )
    res.passed = res.passed and elastic_err < 1e-6 and c["broken_tension"] == 1
    return res


def case_bond_twist() -> CaseResult:
    """Opposite spins about the bond axis: M̄t = k̄s J̄ θ; breaks when |M̄t| R̄ / J̄ reaches c̄."""
    sim = _bonded_pair()
    om = 1.0
    sim.fix([0, 1])
    sim.state.w[0] = (om, 0.0, 0.0)
    sim.state.w[1] = (-om, 0.0, 0.0)
    polar = math.pi * R**4 / 2
    dt = 2e-6
    half = int(0.5 * COH / (KB * R) / (2 * om * dt))
    sim.step(half)
    mt = abs(float(sim.bonds()["mt"][0]))
    elastic_err = abs(mt - KB * polar * 2 * om * dt * half) / (KB * polar * 2 * om * dt * half)
    last, _ = _load_until_break(sim, 4 * half)
    mt_break = abs(float(last["mt"]))
    c = sim.bond_counts()
    res = _result(
        "bond_twist",
        mt_break,
        COH * polar / R,
        0.001,
        "bonded pair twisted: twisting moment at break vs c J / R [N m]",
        elastic_rel_error=elastic_err,
        counts=c,
    )
    res.passed = res.passed and elastic_err < 1e-6 and c["broken_shear"] == 1
    return res


def case_bond_freq() -> CaseResult:
    """A free bonded pair vibrates axially at omega = sqrt(k̄n Ā / m_c)."""
    g0 = 1e-5
    m = RHO * 4 / 3 * math.pi * R**3
    om = math.sqrt(KB * math.pi * R**2 / (m / 2))
    period = 2 * math.pi / om
    sim = _bonded_pair(dt=period / 400, gap=g0)
    v0 = 0.1 * g0 * om
    sim.state.v[0] = (-v0 / 2, 0.0, 0.0)
    sim.state.v[1] = (v0 / 2, 0.0, 0.0)
    d0 = 2 * R + g0
    sep = []
    for _ in range(2000):
        sim.step(1)
        x = sim.state.x.to_numpy()[:2]
        sep.append(x[1, 0] - x[0, 0] - d0)
    sep = np.array(sep)
    t = (np.arange(len(sep)) + 1) * float(sim.dt[None])
    up = np.flatnonzero((sep[:-1] < 0) & (sep[1:] >= 0))
    tc = t[up] - sep[up] * (t[up + 1] - t[up]) / (sep[up + 1] - sep[up])
    measured = float(np.diff(tc).mean())
    return _result(
        "bond_freq",
        measured,
        period,
        0.01,
        "free bonded pair: period of axial vibration vs 2 pi sqrt(m_c / (kn_bar A)) [s]",
        periods=len(tc) - 1,
        amplitude=float(np.abs(sep).max()),
    )


def case_bond_wall() -> CaseResult:
    """A mortar ball bonded under a ceiling holds against gravity (F̄n = -m g), and breaks off
    in tension when gravity is ramped past sigma_c A / m."""
    from ..effects import Gravity

    sim = _sim(_bond_table(local_damping=0.7), capacity=2, dt=2e-6, max_bonds=2)
    grav = Gravity((0, 0, -9.81))
    sim.add_force(grav)
    sim.add_wall(Plane((0, 0, 0), (0, 0, -1), "wall"))
    sim.add_particles([[0, 0, -R]], R, "mortar")
    assert sim.install_bonds(-1e-9, 1e-9) == 1
    m = RHO * 4 / 3 * math.pi * R**3
    sim.step(5000)
    held = float(sim.bonds()["fn"][0]) / (-m * 9.81)
    g_c = TEN * math.pi * R**2 / m
    g = 9.81
    g_break = None
    while g < 3 * g_c:
        g += g_c / 400
        grav.set((0, 0, -g))
        sim.step(25)
        if sim.bond_counts()["broken_tension"]:
            g_break = g
            break
    res = _result(
        "bond_wall",
        g_break or float("inf"),
        g_c,
        0.02,
        "ball bonded under a ceiling, gravity ramped: gravity at pull-off vs sigma_c A / m [m/s^2]",
        held_ratio=held,
    )
    res.passed = res.passed and abs(held - 1) < 1e-3
    return res


def case_bond_contact() -> CaseResult:
    """A mortar ball that hits a wall forms a bond on contact and breaks it on rebound; two
    aggregate balls that collide never bond."""
    sim = _sim(_bond_table(ten=2e3, coh=2e3), capacity=4, dt=2e-7, max_bonds=2)
    sim.add_wall(Plane((0, 0, 0), (0, 0, 1), "wall"))
    sim.add_particles([[0, 0, R + 1e-5]], R, "mortar", v=[[0, 0, -1.0]])
    sim.add_particles(
        [[0.02 - R - 1e-5, 0, 0.02], [0.02 + R + 1e-5, 0, 0.02]],
        R,
        "aggregate",
        v=[[1.0, 0, 0], [-1.0, 0, 0]],
    )
    sim.step(3000)
    c = sim.bond_counts()
    vz = float(sim.state.v[0][2])
    measured = c["formed"] + c["broken_tension"] + c["broken_shear"]
    res = _result(
        "bond_contact",
        measured,
        2,
        0,
        "ball hits a wall: bonds formed + broken (expect 1 + 1); colliding aggregate balls form none",
        relative=False,
        counts=c,
        rebound_vz=vz,
    )
    res.passed = res.passed and c["formed"] == 1 and vz > 0
    return res


def _bounded_table(
    stretch: float = 0.0,
    max_gap: float = 0.0,
    min_overlap: float = 0.0,
    anchored: bool = False,
    ten: float = TEN,
):
    """The bond cases' table with a bounded bond and formation rules (``ParallelBond``)."""
    from dataclasses import replace

    t = _bond_table(ten=ten, coh=ten)
    for a, b in (("mortar", "mortar"), ("mortar", "wall")):
        bp = t.bond(t.index(a), t.index(b))
        if stretch > 0:
            bp = bp.with_rupture_stretch(stretch * R)  # R_min = R: both pieces are R
        t.set_bond(
            a,
            b,
            replace(
                bp,
                max_gap=max_gap,
                arm_at_contact=stretch > 0 or max_gap > 0,
                form_min_overlap=min_overlap,
                form_to_anchored=anchored,
            ),
        )
    return t


def case_bond_stretch() -> CaseResult:
    """A bond given the rupture stretch s R (``ParallelBond.with_rupture_stretch``: k̄n = σ̄c /
    (s R)) breaks in tension when its gap reaches s R, whatever its strength, at the force σ̄c Ā
    (as in ``bond_tension``).  Measured with two strengths 100x apart."""
    s = 0.2
    out = []
    for ten in (1e4, 1e6):
        sim = _sim(_bounded_table(stretch=s, ten=ten), capacity=4, dt=2e-6, max_bonds=4)
        sim.add_particles([[-R, 0, 0], [R, 0, 0]], R, "mortar")
        assert sim.install_bonds(-1e-9, 1e-9) == 1
        udot = 0.05
        sim.fix([0, 1])
        sim.state.v[1] = (udot, 0.0, 0.0)
        last, k = _load_until_break(sim, 200000)
        x = sim.state.x.to_numpy()[:2, 0]
        # the step that breaks it adds its increment, sees the stretch beyond s R and moves to it
        gap_at_break = x[1] - x[0] - 2 * R
        out.append((gap_at_break, -float(last["fn"]), ten, sim.bond_counts()))
    step_gap = udot * 2e-6
    gap = out[0][0]
    res = _result(
        "bond_stretch",
        gap,
        s * R,
        step_gap / (s * R),
        "bond with rupture stretch 0.2 pulled apart: gap at break vs s R_min [m], for strengths 1e4 and "
        "1e6 Pa (tolerance: one step's travel)",
        gaps=[o[0] for o in out],
        forces=[o[1] for o in out],
    )
    area = math.pi * R**2
    forces_ok = all(abs(f - ten * area) <= ten * area * 2 * step_gap / (s * R) for _, f, ten, _ in out)
    gaps_ok = abs(out[1][0] - s * R) <= step_gap
    res.passed = res.passed and forces_ok and gaps_ok and all(c["broken_tension"] == 1 for *_, c in out)
    return res


def case_bond_max_gap() -> CaseResult:
    """A bond with a maximum gap g breaks when its surfaces are more than g R_min apart, even when
    it is far from its strength (a stiff, strong bond opened slowly by a fixed partner)."""
    g = 0.1
    sim = _sim(_bounded_table(max_gap=g, ten=1e12), capacity=4, dt=2e-6, max_bonds=4)
    sim.add_particles([[-R, 0, 0], [R, 0, 0]], R, "mortar")
    assert sim.install_bonds(-1e-9, 1e-9) == 1
    udot = 0.05
    sim.fix([0, 1])
    sim.state.v[1] = (udot, 0.0, 0.0)
    _, k = _load_until_break(sim, 200000)
    x = sim.state.x.to_numpy()[:2, 0]
    gap = x[1] - x[0] - 2 * R - udot * 2e-6
    c = sim.bond_counts()
    res = _result(
        "bond_max_gap",
        gap,
        g * R,
        udot * 2e-6 / (g * R),
        "bond with maximum gap 0.1 R opened: gap at break vs g R_min [m] (tolerance: one step's travel)",
        counts=c,
    )
    res.passed = res.passed and c.get("broken_gap") == 1 and c["broken_tension"] == 0
    return res


def case_bond_impact_rule() -> CaseResult:
    """Bonds formed only by a pressed contact with the wall or with an anchored particle: a ball
    laid on the wall with an overlap below the threshold does not bond, one pressed beyond it
    does and is anchored; two free balls in contact never bond; a free ball pressed onto the
    anchored one bonds and is anchored too.  Measured: bonds formed (expect 2)."""
    sim = _sim(_bounded_table(min_overlap=0.02, anchored=True), capacity=8, dt=2e-6, max_bonds=4)
    sim.add_wall(Plane((0, 0, 0), (0, 0, 1), "wall"))
    light, pressed = 0.005 * R, 0.05 * R  # overlaps with the wall
    sim.add_particles([[0.0, 0.0, R - light], [0.02, 0.0, R - pressed]], R, "mortar")  # 0: light, 1: pressed
    sim.add_particles(
        [[-0.02, 0.0, 0.02], [-0.02 + 2 * R - pressed, 0.0, 0.02]], R, "mortar"
    )  # 2, 3: free pair
    sim.add_particles([[0.02, 0.0, 3 * R - 2 * pressed]], R, "mortar")  # 4: pressed onto 1
    sim.fix(range(5))  # held where they are: only the formation rule acts
    sim.step(2)
    anchored = sim.state.anchored.to_numpy()[:5].tolist()
    c = sim.bond_counts()
    res = _result(
        "bond_impact_rule",
        c["formed"],
        2,
        0,
        "bonds only in pressed contacts with the wall or an anchored particle: bonds formed "
        "(light touch on the wall 0, pressed 1, free pair 0, pressed onto the anchored ball 1)",
        relative=False,
        anchored=anchored,
        counts=c,
    )
    res.passed = res.passed and anchored == [0, 1, 0, 0, 1]
    return res
