"""Benchmark scene "pack": n^3 spheres on a touching simple cubic lattice in a box, gravity.

Centres at R + 2 R i; floor z = 0 and side walls x = 0, x = L, y = 0, y = L (L = 2 R n);
gravity -9.81 z; 5000 timed steps.  Prints particle-steps per second and peak memory.

    python benchmarks/pack.py --n 32 --threads 2 --json
    python benchmarks/pack.py --n 32 --ranks 2 --json     # two processes, one slab each
"""

from __future__ import annotations

import functools
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402


def lattice(n: int) -> np.ndarray:
    c = C.R + 2.0 * C.R * np.arange(n, dtype=np.float64)
    x, y, z = np.meshgrid(c, c, c, indexing="ij")
    return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)


def make_sim(n: int, serial=None, capacity: int | None = None):
    """The pack's box, walls and gravity, without particles."""
    import taichi_shotcrete as ts
    from taichi_shotcrete.effects import Gravity
    from taichi_shotcrete.simulation import Simulation

    L = 2.0 * C.R * n
    m = 2.0e-3
    sim = Simulation(
        C.materials(),
        ((-m, -m, -m), (L + m, L + m, L + 2 * m)),
        capacity=capacity or n**3,
        dt=C.DT,
        skin=C.R,
        max_neighbors=12,
        max_walls=5,
        serial=serial,
    )
    for point, normal in (
        ((0, 0, 0), (0, 0, 1)),
        ((0, 0, 0), (1, 0, 0)),
        ((L, 0, 0), (-1, 0, 0)),
        ((0, 0, 0), (0, 1, 0)),
        ((0, L, 0), (0, -1, 0)),
    ):
        sim.add_wall(ts.Plane(point, normal, "wall"))
    sim.add_force(Gravity((0.0, 0.0, -C.G)))
    return sim


def main(argv=None) -> dict:
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=20, help="lattice edge (n^3 spheres; peers: 20, 32, 48)")
    args = p.parse_args(argv)
    if args.n < 1:
        p.error(f"setting '--n' = {args.n}: allowed range n >= 1")
    if args.ranks < 1:
        p.error(f"setting '--ranks' = {args.ranks}: allowed range ranks >= 1")
    n = args.n
    x = C.read_xyzr(args.init) if args.init else lattice(n)
    if args.ranks > 1:
        return C.run_slabs_timed(
            functools.partial(make_sim, n, None, len(x)), x, args.steps or 5000, args, "pack", {"n": n}
        )
    import taichi_shotcrete as ts

    ts.init(arch=args.arch, precision=args.precision, threads=args.threads)
    sim = make_sim(n, C.serial_arg(args), len(x))
    sim.add_particles(x, C.R, "ball")
    return C.run_timed(sim, args.steps or 5000, args, "pack", {"n": n})


if __name__ == "__main__":
    main()
