"""Verification cases of the yielding bond (``ParallelBond.yields``, ``contact/parallel_bond.py``
"Yield"): held at its strength in tension and in shear, broken only at its maximum gap, with the
work it took in closed form."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..walls import Plane
from .bonds import COH, TEN, _bond_table
from .common import CaseResult, R, _result, _sim

STRETCH = 0.1  # elastic stretch delta_e / R: k̄n = σ̄c / (0.1 R)
GAP = 0.5  # maximum gap g / R
DT = 2e-6
UDOT = 0.05  # [m/s] the partner's speed


def _yielding(on_wall: bool = False):
    """Two mortar balls bonded along x, or (``on_wall``) one bonded onto a floor, held (fixed)."""
    t = _bond_table(ten=TEN, coh=COH)
    for a, b in (("mortar", "mortar"), ("mortar", "wall")):
        bp = t.bond(t.index(a), t.index(b)).with_rupture_stretch(STRETCH * R)
        t.set_bond(a, b, replace(bp, max_gap=GAP, arm_at_contact=True, yields=True))
    sim = _sim(t, capacity=4, dt=DT, max_bonds=4)
    if on_wall:
        sim.add_wall(Plane((0, 0, 0), (0, 0, 1), "wall"))
        sim.add_particles([[0, 0, R]], R, "mortar")
    else:
        sim.add_particles([[-R, 0, 0], [R, 0, 0]], R, "mortar")
    assert sim.install_bonds(-1e-9, 1e-9) == 1
    sim.fix(range(1 if on_wall else 2))
    return sim


def _trace(sim, steps: int):
    """(gap [m], normal force [N], |shear force| [N], status) of particle 0's bond after each step
    (the gap: between the two balls; with one ball, its height over the floor less R)."""
    out = []
    two = int(sim.state.n_used[None]) > 1
    for _ in range(steps):
        sim.step(1)
        x = sim.state.x.to_numpy()[:2]
        gap = float(np.linalg.norm(x[1] - x[0]) - 2 * R) if two else float(x[0][2] - R)
        st = int(sim.bond_store.status[0, 0]) if int(sim.bond_store.n_used[0]) > 0 else 0
        fs = float(np.linalg.norm(sim.bond_store.fs[0, 0].to_numpy()))
        out.append((gap, float(sim.bond_store.fn[0, 0]), fs, st))
        if st != 1:
            break
    return out


def case_bond_yield_tension() -> CaseResult:
    """A yielding bond pulled apart at constant speed: F̄n = -min(k̄n Ā u, σ̄c Ā) while the gap u is
    below g R, then it breaks at the gap (``BROKEN_GAP``), never in tension.  Measured: the work
    it took, ∫F du, against σ̄c Ā (g R - δ_e / 2), δ_e = σ̄c / k̄n (the figure ``shotcrete bonds``
    gives for a yielding bond's energy capacity)."""
    sim = _yielding()
    sim.state.v[1] = (UDOT, 0.0, 0.0)
    steps = int(1.2 * GAP * R / (UDOT * DT))
    tr = _trace(sim, steps)
    area = math.pi * R**2
    fc = TEN * area
    kna = TEN / (STRETCH * R) * area
    intact = [t for t in tr if t[3] == 1]
    # the bond's force is set by the gap at the start of the step it is updated in (one step behind)
    gaps = np.array([0.0] + [t[0] for t in intact[:-1]]) + UDOT * DT
    forces = -np.array([t[1] for t in intact])
    expected = np.minimum(kna * gaps, fc)
    worst = float(np.max(np.abs(forces - expected))) / fc
    work = float(np.sum(forces) * UDOT * DT)
    closed = fc * (GAP * R - 0.5 * STRETCH * R)
    c = sim.bond_counts()
    step = UDOT * DT / (STRETCH * R)
    res = _result(
        "bond_yield_tension",
        work,
        closed,
        2 * step,
        "yielding bond pulled apart until its maximum gap 0.5 R: work taken vs sigma_c A (g R - "
        "delta_e / 2) [J] (tolerance: two steps' increment)",
        force_worst_rel_error=worst,
        broke_at_gap_over_r=tr[-1][0] / R,
        counts=c,
    )
    res.passed = (
        res.passed
        and worst < 1e-6
        and c.get("broken_gap") == 1
        and c["broken_tension"] == 0
        # seen beyond g R at the start of a step, after it the gap is up to two steps' travel past
        and 0.0 < tr[-1][0] - GAP * R <= 2.001 * UDOT * DT
    )
    return res


def case_bond_yield_shear() -> CaseResult:
    """A ball bonded onto a floor by a yielding bond, slid along it at constant speed (no normal
    motion, φ̄ = 0): |F̄s| = min(k̄s Ā u, c̄ Ā); slid five times its elastic reach it holds at c̄ Ā
    and stays intact (it breaks only at its gap)."""
    sim = _yielding(on_wall=True)
    sim.state.v[0] = (UDOT, 0.0, 0.0)
    ks_a = TEN / (STRETCH * R) * math.pi * R**2  # k̄s = k̄n: the table's ratio is 1
    reach = COH * math.pi * R**2 / ks_a
    steps = int(5 * reach / (UDOT * DT))
    tr = _trace(sim, steps)
    area = math.pi * R**2
    fs = np.array([t[2] for t in tr])
    u = UDOT * DT * np.arange(1, len(tr) + 1)
    expected = np.minimum(ks_a * u, COH * area)
    worst = float(np.max(np.abs(fs - expected))) / (COH * area)
    res = _result(
        "bond_yield_shear",
        float(fs[-1]) / area,
        COH,
        1e-9,
        "yielding bond sheared five times its elastic reach: shear stress held vs c [Pa]",
        force_worst_rel_error=worst,
        counts=sim.bond_counts(),
    )
    res.passed = res.passed and worst < 1e-6 and tr[-1][3] == 1 and len(tr) == steps
    return res
