"""The Simulation's one step path and its run-time doors: a force term with its own kernel
(a launch per phase) against the same force compiled into the step (fused); switching the
material table; the contact-term registry."""

import numpy as np
import pytest
import taichi as ti

import taichi_shotcrete as ts
from taichi_shotcrete.contact import TERMS, PasteViscosity, RollingResistance
from taichi_shotcrete.effects import Gravity
from taichi_shotcrete.errors import SettingError
from taichi_shotcrete.simulation import Simulation

BOX = ((-0.5, -0.5, -0.5), (0.5, 0.5, 0.5))
G = (0.0, 0.0, -9.81)


def _table(rolling=0.0):
    t = ts.MaterialTable([ts.Material("ball", 2000.0), ts.Material("wall", 2000.0)])
    c = ts.LinearContact(kn=1e5, ks=3e4, mu=0.4, beta=0.2, rolling_friction=rolling)
    t.set_pair("ball", "ball", c)
    t.set_pair("ball", "wall", c)
    return t


@ti.data_oriented
class KernelGravity:
    """Gravity as a term with its own kernel (``apply``), not a per-particle ``force``."""

    def bind(self, sim) -> None:
        self.sim = sim

    @ti.kernel
    def _apply(self, gz: ti.f64):
        st = self.sim.state
        for i in range(st.n_used[None]):
            if st.active[i] != 0:
                st.f[i] += st.m[i] * ti.Vector([0.0, 0.0, gz])

    def apply(self, sim) -> None:
        self._apply(G[2])


def _falling(term, n=20, steps=400, dt=1e-5):
    sim = Simulation(_table(), BOX, capacity=n, dt=dt)
    sim.add_wall(ts.Plane((0, 0, -0.02), (0, 0, 1), "wall"))
    sim.add_force(term)
    rng = np.random.default_rng(4)
    sim.add_particles(
        rng.uniform(-0.01, 0.01, (n, 3)) * [1, 1, 0] + [0, 0, 0.01],
        2e-3,
        "ball",
        v=rng.normal(0, 0.1, (n, 3)),
    )
    sim.step(steps)
    return sim


def test_a_kernel_term_steps_per_phase_and_equals_the_compiled_term():
    """A term with ``apply`` makes every step a launch per phase (no fused launch); the
    result is the fused path's with the same force as a compiled ``force(sim, i)``, to
    rounding (the same arithmetic in the same order; LLVM may contract multiply-adds
    differently in the two kernels: 1 of 60 coordinates differed by 1.4e-17 on an AMD EPYC),
    and a free particle falls as the leapfrog's closed form says: z_n = z_0 + n dt (v_0 +
    (n + 1) g dt / 2)."""
    a = _falling(Gravity(G))
    b = _falling(KernelGravity())
    assert a.kernel_terms == [] and len(b.kernel_terms) == 1
    for k in ("x", "v", "w"):
        np.testing.assert_allclose(
            getattr(a.state, k).to_numpy(), getattr(b.state, k).to_numpy(), rtol=1e-13, atol=1e-15
        )
    sim = Simulation(_table(), BOX, capacity=1, dt=1e-5)
    sim.add_force(KernelGravity())
    sim.add_particles([[0.0, 0.0, 0.0]], 2e-3, "ball", v=[[0.0, 0.0, 0.3]])
    n, dt = 500, 1e-5
    sim.step(n)
    z = float(sim.state.x.to_numpy()[0, 2])
    assert z == pytest.approx(n * dt * (0.3 + (n + 1) * G[2] * dt / 2), rel=1e-12)


def test_set_materials_changes_numbers_not_structure():
    sim = _falling(Gravity(G), n=4, steps=10)
    t2 = _table()
    t2.set_pair("ball", "wall", ts.LinearContact(kn=2e5, ks=6e4, mu=0.1, beta=0.5))
    sim.set_materials(t2)
    assert sim.tables.kn.to_numpy()[0, 1] == 2e5 and sim.tables.mu.to_numpy()[1, 0] == pytest.approx(0.1)
    other = ts.MaterialTable([ts.Material("stone", 2000.0), ts.Material("wall", 2000.0)])
    with pytest.raises(SettingError, match="materials"):
        sim.set_materials(other)
    with pytest.raises(SettingError, match="rolling_friction"):
        sim.set_materials(_table(rolling=0.1))  # built without the rolling term


def test_contact_terms_are_compiled_in_when_the_table_needs_them():
    assert TERMS == {"rolling": RollingResistance, "viscous": PasteViscosity}
    plain = Simulation(_table(), BOX, capacity=2)
    rolling = Simulation(_table(rolling=0.2), BOX, capacity=2)
    forced = Simulation(_table(), BOX, capacity=2, rolling=True)
    assert plain.terms == [] and not plain.rolling
    assert [type(t) for t in rolling.terms] == [RollingResistance] and rolling.rolling
    assert forced.rolling and not RollingResistance.needed(_table())
    assert not plain.viscous and not PasteViscosity.needed(_table())
