"""Verification cases of the neighbour search: the dense grid's candidate pairs against brute
force, monodisperse and at radius ratio 12."""

from __future__ import annotations

import numpy as np

from .. import runtime
from ..materials import LinearContact
from .common import KN, CaseResult, _result, _sim, _table


# ---------------------------------------------------------------- neighbour search
def _grid_case(
    name: str, ratio: float, n_small: int, n_large: int, seed: int, serial: bool | None = None
) -> CaseResult:
    from ..neighbor.brute import brute_force_pairs

    rng = np.random.default_rng(seed)
    r_small = 1e-3
    lo, hi = np.zeros(3), np.full(3, 0.08)
    rs = rng.uniform(r_small, 1.5 * r_small, n_small)
    rl = rng.uniform(0.5 * ratio * r_small, ratio * r_small, n_large) if n_large else np.zeros(0)
    r = np.concatenate([rs, rl])
    x = rng.uniform(lo, hi, (len(r), 3))
    # particles on fine-cell edges and on the domain faces
    skin = r_small
    h = 2 * min(r.max(), 2.0 * r.min()) + skin
    k = min(60, n_small)
    x[:k] = np.minimum(np.round(x[:k] / h) * h, hi)
    x[k : k + 10, 0] = lo[0]
    x[k + 10 : k + 20, 1] = hi[1]
    x[k + 20 : k + 30, 2] = hi[2] * (1 - 1e-15)
    table = _table(LinearContact(kn=KN))
    sim = _sim(table, domain=(lo, hi), capacity=len(r), dt=1e-7, max_neighbors=64, skin=skin, serial=serial)
    sim.add_particles(x, r, "ball")
    sim.prepare()

    def mismatches() -> tuple[int, int]:
        got = sim.nbr.pairs()
        active = sim.state.active.to_numpy()[: len(r)]
        want = brute_force_pairs(sim.state.x.to_numpy()[: len(r)], r, skin, active)
        a = {tuple(p) for p in got.tolist()}
        b = {tuple(p) for p in want.tolist()}
        return len(a ^ b) + (len(got) - len(a)), len(b)  # missing, extra, or listed twice

    bad1, pairs1 = mismatches()
    # move everything and rebuild: cells left by the first build must not leak into the second
    x2 = np.clip(x + rng.uniform(-4e-3, 4e-3, x.shape), lo, hi)
    sim.state.x.from_numpy(
        np.vstack([x2, np.zeros((sim.state.capacity - len(r), 3))]).astype(runtime.np_real())
    )
    sim._build()
    bad2, pairs2 = mismatches()
    return _result(
        name,
        bad1 + bad2,
        0,
        0,
        f"dense grid vs brute force, {len(r)} spheres, radius ratio "
        f"{r.max() / r.min():.1f}, two builds: pairs missing, extra or repeated",
        relative=False,
        pairs=[pairs1, pairs2],
        two_level=sim.nbr.two_level,
        removed=sim.removed_count,
    )


def case_grid_mono() -> CaseResult:
    return _grid_case("grid_mono", 1.5, 3000, 0, 7)


def case_grid_poly12() -> CaseResult:
    return _grid_case("grid_poly12", 12.0, 3000, 60, 11, serial=False)  # the parallel (atomic) path
