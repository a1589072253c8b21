"""One simulation over two processes (slab decomposition) against the same run in one."""

import functools

import numpy as np
import pytest

import taichi_shotcrete as ts
from taichi_shotcrete.effects import Gravity
from taichi_shotcrete.errors import SettingError, SimulationError
from taichi_shotcrete.simulation import Simulation
from taichi_shotcrete.slabs import deal, ghost_sets, run_slabs

R = 2.0e-3
BOX = 0.06


def build_box(capacity: int, serial=None, bonds: int = 0):
    """A closed box with gravity and the linear model; no particles."""
    t = ts.MaterialTable([ts.Material("ball", 2500.0, 0.0), ts.Material("wall", 2500.0, 0.0)])
    c = ts.LinearContact(kn=2.0e4, ks=1.0e4, mu=0.4, beta=0.3, beta_s=0.0)
    t.set_pair("ball", "ball", c)
    t.set_pair("ball", "wall", c)
    m = 5e-3
    sim = Simulation(
        t,
        ((-m, -m, -m), (BOX + m, BOX + m, BOX + m)),
        capacity=capacity,
        dt=2e-6,
        skin=0.5 * R,
        max_neighbors=16,
        max_walls=6,
        serial=serial,
        max_bonds=bonds,
    )
    for point, normal in (
        ((0, 0, 0), (0, 0, 1)),
        ((0, 0, 0), (1, 0, 0)),
        ((BOX, 0, 0), (-1, 0, 0)),
        ((0, 0, 0), (0, 1, 0)),
        ((0, BOX, 0), (0, -1, 0)),
        ((0, 0, BOX), (0, 0, -1)),
    ):
        sim.add_wall(ts.Plane(point, normal, "wall"))
    sim.add_force(Gravity((0.0, 0.0, -9.81)))
    return sim


def fail_build(capacity: int):
    raise RuntimeError("builder failed on purpose")


def _start(n=600, seed=3):
    """Spheres on a jittered lattice, moving fast enough to cross slab faces and to
    need several list rebuilds in a few hundred steps."""
    rng = np.random.default_rng(seed)
    k = int(np.ceil(n ** (1 / 3)))
    c = np.linspace(2 * R, BOX - 2 * R, k)
    x = np.stack(np.meshgrid(c, c, c, indexing="ij"), -1).reshape(-1, 3)[:n]
    x = x + rng.uniform(-0.2 * R, 0.2 * R, x.shape)
    v = rng.normal(0.0, 1.5, x.shape)
    return x, v


def test_deal_and_ghost_sets():
    coord = np.array([0.5, 0.1, 0.9, 0.3, 0.7, 0.2])
    owner = deal(coord, 2)
    assert owner.tolist() == [1, 0, 1, 0, 1, 0]  # three lowest to rank 0
    x = np.stack([coord, np.zeros(6), np.zeros(6)], 1)
    ghosts, sends = ghost_sets(x, np.ones(6, bool), owner, 2, width=0.25)
    # 0.5 (rank 1) is within 0.25 of 0.3 (rank 0), and no other pair across ranks is
    assert set(ghosts[0].tolist()) >= {0} and set(ghosts[1].tolist()) >= {3}
    # everything a rank lists lies within two cell edges of one of its own
    for p in range(2):
        for g in ghosts[p]:
            assert np.min(np.abs(coord[owner == p] - coord[g])) < 2 * 0.25
    assert set(sends[0].tolist()) == set(ghosts[1].tolist())
    assert set(sends[1].tolist()) == set(ghosts[0].tolist())
    # a rank-1 particle far inside rank 0's side (mixed ranks): only its neighbours are ghosts
    x2 = np.vstack([x, [[0.12, 0.0, 0.0]]])
    owner2 = np.append(owner, 1)
    ghosts2, _ = ghost_sets(x2, np.ones(7, bool), owner2, 2, width=0.05)
    assert 6 in ghosts2[0].tolist() and 1 in ghosts2[1].tolist() and 2 not in ghosts2[0].tolist()


@pytest.mark.parametrize("ranks", [2])
def test_slabs_match_one_process(ranks):
    x, v = _start()
    steps = 300
    res = run_slabs(
        functools.partial(build_box, len(x)),
        [{"x": x, "r": R, "material": "ball", "v": v}],
        steps,
        ranks=ranks,
        warmup=0,
        timeout=600,
    )
    assert res["regroups"] > 1  # ghost sets were recomputed while the spheres moved
    sim = build_box(len(x), serial=True)
    sim.add_particles(x, R, "ball", v=v)
    sim.step(steps)
    s = sim.state.snapshot()
    n = len(x)
    owner = res["owner"]
    assert set(np.unique(owner)) == set(range(ranks))
    # some spheres changed slab: their force came across the face from the other rank
    crossed = np.sign(s["x"][:n, 0] - np.median(x[:, 0])) != np.sign(x[:, 0] - np.median(x[:, 0]))
    assert crossed.sum() > 10
    np.testing.assert_array_equal(res["active"], s["active"][:n])
    # the same pairs in the same order in each rank as in one process: bitwise equal states
    np.testing.assert_array_equal(res["x"], s["x"][:n])
    np.testing.assert_array_equal(res["v"], s["v"][:n])
    np.testing.assert_array_equal(res["w"], s["w"][:n])
    assert [d["builds"] for d in res["ranks"]] == [sim.nbr.builds] * ranks
    pp, pw = sim.contacts()
    assert res["pairs"] == pp and res["wall_contacts"] == pw


def test_slabs_bad_settings():
    x, _ = _start(50)
    g = [{"x": x, "r": R, "material": "ball"}]
    with pytest.raises(SettingError, match="ranks"):
        run_slabs(functools.partial(build_box, len(x)), g, 10, ranks=0)
    with pytest.raises(SettingError, match="axis"):
        run_slabs(functools.partial(build_box, len(x)), g, 10, axis=3)
    with pytest.raises(SimulationError, match="builder failed on purpose"):
        run_slabs(functools.partial(fail_build, len(x)), g, 10, ranks=2, timeout=300)
    with pytest.raises(SimulationError, match="max_bonds"):
        run_slabs(functools.partial(build_box, len(x), None, 4), g, 10, ranks=2, timeout=300)
