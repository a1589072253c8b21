"""Verlet lists measured against a common drift: a jet that flies as a whole keeps its lists,
and no contact is ever missed (every overlapping pair is listed at every step)."""

import numpy as np

import taichi_shotcrete as ts
from taichi_shotcrete.neighbor.brute import brute_force_pairs
from taichi_shotcrete.simulation import Simulation

R = 2.0e-3


def _cloud(drift: bool, steps: int = 400, check: bool = True):
    rng = np.random.default_rng(11)
    t = ts.MaterialTable([ts.Material("ball", 1500.0)])
    t.set_pair("ball", "ball", ts.LinearContact(kn=5e3, ks=2e3, mu=0.3, beta=0.2))
    sim = Simulation(t, ((-0.05, -0.05, -0.05), (0.2, 0.05, 0.05)), capacity=400, dt=1e-6, skin=R)
    # a loose cloud in a 4 cm cube: 20 m/s along x, +-0.5 m/s relative
    x = rng.uniform(-0.02, 0.02, (400, 3))
    keep = [0]
    for i in range(1, len(x)):  # no initial overlaps
        if np.min(np.linalg.norm(x[keep] - x[i], axis=1)) > 2.2 * R:
            keep.append(i)
    x = x[keep]
    v = rng.normal(0.0, 0.5, x.shape) + np.array([20.0, 0.0, 0.0])
    sim.add_particles(x, R, "ball", v=v)
    sim.prepare()
    if not drift:
        sim.nbr.drift_auto[None] = 0
        sim.nbr.drift[None] = [0.0, 0.0, 0.0]
    n = len(x)
    missed = 0
    touching = 0
    for _ in range(steps):
        sim.step(1)
        if check:
            s = sim.state.snapshot()
            over = brute_force_pairs(s["x"][:n], s["r"][:n], 0.0)
            touching += len(over)
            listed = {tuple(p) for p in sim.nbr.pairs()}
            missed += sum(tuple(p) not in listed for p in over)
    return sim, missed, touching


def test_drift_keeps_the_lists_of_a_flying_cloud_and_misses_nothing():
    sim, missed, touching = _cloud(drift=True)
    assert touching > 20  # spheres did collide in flight
    assert missed == 0
    # 400 steps x 20 um of common travel = 8 mm, 8 half-skins: an absolute test rebuilds every
    # 50 steps; the relative spread (0.5 m/s x 0.4 ms ~ 0.2 mm) stays under a half-skin
    assert sim.nbr.builds <= 3
    drift = sim.nbr.drift.to_numpy()
    assert abs(drift[0] - 20.0) < 2.0


def test_without_drift_the_same_cloud_rebuilds_often_with_the_same_result():
    a, missed_a, _ = _cloud(drift=True, check=False)
    b, missed_b, _ = _cloud(drift=False, check=True)
    assert missed_b == 0
    assert b.nbr.builds >= 8
    n = a.state.count
    np.testing.assert_allclose(a.state.x.to_numpy()[:n], b.state.x.to_numpy()[:n], rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.state.v.to_numpy()[:n], b.state.v.to_numpy()[:n], rtol=0, atol=1e-9)


def test_grids_of_different_domains_share_one_allocation():
    """The cell arrays are allocated in powers of two, so domains of different lengths share
    field shapes, and compiled kernels: here the field groups' two spray distances (the scene's
    boxes 0.9 and 1.3 m long, 1.2 m across, 10 mm cells); each allocation holds its cells and
    less than twice as many."""
    import taichi as ti

    from taichi_shotcrete.neighbor.grid import DenseGrid

    grids = [DenseGrid((-0.2, -0.6, -0.6), (x, 0.6, 0.6), 0.01, 64, ti.f64) for x in (0.7, 1.1)]
    assert grids[0].n_cells != grids[1].n_cells
    assert len({g.count.shape for g in grids}) == 1
    for g in grids:
        assert g.n_cells <= g.count.shape[0] < 2 * g.n_cells and g.start.shape == g.count.shape
