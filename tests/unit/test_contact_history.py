"""Contact history must survive neighbour-list rebuilds unchanged."""

import numpy as np

import taichi_shotcrete as ts
from taichi_shotcrete.simulation import Simulation


def _collide(rebuild_every: int | None):
    t = ts.MaterialTable([ts.Material("ball", 1500.0), ts.Material("wall", 1500.0)])
    t.set_pair("ball", "ball", ts.LinearContact(kn=1e5, ks=3e4, mu=0.5, beta=0.2))
    t.set_pair("ball", "wall", ts.LinearContact(kn=1e5, ks=3e4, mu=0.5, beta=0.2))
    sim = Simulation(t, ((-0.1,) * 3, (0.1,) * 3), capacity=4, dt=5e-8)
    r = 2.5e-3
    sim.add_wall(ts.Plane((0, 0, -r), (0, 0, 1), "wall"))
    dx = 0.5 * np.sqrt(3.0) * r - 1e-6  # touching at an angle: |x_b - x_a| just below 2 r
    sim.add_particles(
        [[-dx, -0.5 * r, 0], [dx, 0.5 * r, 0]],
        r,
        "ball",
        v=[[0.5, 0.3, -0.4], [-0.5, 0.0, -0.4]],
        w=[[0, 0, 80.0], [30.0, 0, 0]],
    )
    touched = 0
    for k in range(1500):
        sim.step(1)
        if rebuild_every and k % rebuild_every == 0:
            sim._build()
        touched += int(sim.nbr.hist.to_numpy()[:2].any())
    return sim.state.v.to_numpy()[:2], sim.state.w.to_numpy()[:2], touched


def test_history_survives_rebuilds():
    v1, w1, touched = _collide(None)
    v2, w2, _ = _collide(7)
    assert touched > 100  # the pair really was in sliding/sticking contact
    np.testing.assert_array_equal(v1, v2)
    np.testing.assert_array_equal(w1, w2)
