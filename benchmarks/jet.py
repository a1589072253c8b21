"""Benchmark scene "jet": 20,000 spheres at 20 m/s into a plane wall (no gravity).

Spheres are placed by seeded random sequential addition (seed 12345, batches of 4096 draws of
x ~ U(R, L - R), rho = (Rc - R) sqrt(U), theta ~ U(0, 2 pi)) without overlap in a cylinder of
radius Rc = 25 mm along +x at solid fraction 0.30; all move at 20 m/s along +x towards a
plane wall 20 mm beyond the cylinder's front; 20,000 timed steps.

    python benchmarks/jet.py --threads 2 --json
"""

from __future__ import annotations

import functools
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402

N = 20000
RCYL = 25.0e-3
PHI = 0.30
V0 = 20.0
GAP = 20.0e-3
SEED = 12345
LENGTH = N * (4.0 / 3.0 * math.pi * C.R**3) / (PHI * math.pi * RCYL**2)
WALL_X = LENGTH + GAP


def rsa_cylinder(n: int = N, seed: int = SEED) -> np.ndarray:
    """Random sequential addition in the cylinder (draw order as specified above)."""
    rng = np.random.default_rng(seed)
    r = C.R
    h = 2.0 * r
    occupied: dict[tuple[int, int, int], list[int]] = {}
    pos = np.empty((n, 3))
    k = 0
    d2min = (2.0 * r) ** 2
    while k < n:
        xs = rng.uniform(r, LENGTH - r, 4096)
        rho = (RCYL - r) * np.sqrt(rng.uniform(0.0, 1.0, 4096))
        th = rng.uniform(0.0, 2.0 * math.pi, 4096)
        cand = np.stack([xs, rho * np.cos(th), rho * np.sin(th)], axis=1)
        for p in cand:
            key = (int(p[0] / h), int((p[1] + RCYL) / h), int((p[2] + RCYL) / h))
            near = [
                q
                for a in (-1, 0, 1)
                for b in (-1, 0, 1)
                for c in (-1, 0, 1)
                for q in occupied.get((key[0] + a, key[1] + b, key[2] + c), ())
            ]
            if near and (((pos[near] - p) ** 2).sum(1) < d2min).any():
                continue
            pos[k] = p
            occupied.setdefault(key, []).append(k)
            k += 1
            if k == n:
                break
    return pos


def initial_state(path: str | None) -> np.ndarray:
    if path:
        return C.read_xyzr(path)
    cache = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "outputs", "bench_jet_init.npy")
    if os.path.exists(cache):
        return np.load(cache)
    x = rsa_cylinder()
    os.makedirs(os.path.dirname(cache), exist_ok=True)
    np.save(cache, x)
    return x


def main(argv=None) -> dict:
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--side", type=float, default=0.9, help="domain half width sideways [m]")
    p.add_argument(
        "--n",
        type=int,
        default=N,
        help=f"use only the first n spheres of the RSA set (default {N}: the scene as defined)",
    )
    args = p.parse_args(argv)
    if args.ranks < 1:
        p.error(f"setting '--ranks' = {args.ranks}: allowed range ranks >= 1")
    x = initial_state(args.init) if args.n == N else rsa_cylinder(args.n)
    v = np.tile([V0, 0.0, 0.0], (len(x), 1))
    if args.ranks > 1:  # slabs across the jet (along y): each rank gets a half of the column
        return C.run_slabs_timed(
            functools.partial(make_sim, args.side, len(x), None),
            x,
            args.steps or 20000,
            args,
            "jet",
            {"wall_x": WALL_X},
            v=v,
            axis=1,
        )
    import taichi_shotcrete as ts

    ts.init(arch=args.arch, precision=args.precision, threads=args.threads)
    sim = make_sim(args.side, len(x), C.serial_arg(args))
    sim.add_particles(x, C.R, "ball", v=v)
    out = C.run_timed(sim, args.steps or 20000, args, "jet", {"wall_x": WALL_X})
    return out


def make_sim(side: float, capacity: int, serial=None):
    """The jet's box and wall, without spheres."""
    import taichi_shotcrete as ts
    from taichi_shotcrete.simulation import Simulation

    s = side
    sim = Simulation(
        C.materials(),
        ((-0.01, -s, -s), (WALL_X + 2e-3, s, s)),
        capacity=capacity,
        dt=C.DT,
        skin=C.R,
        max_neighbors=24,
        max_walls=1,
        serial=serial,
    )
    sim.add_wall(ts.Plane((WALL_X, 0, 0), (-1, 0, 0), "wall"))
    return sim


if __name__ == "__main__":
    main()
