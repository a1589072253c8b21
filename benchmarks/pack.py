"""Benchmark scene "pack": n^3 spheres on a touching simple cubic lattice in a box, gravity.

Centres at R + 2 R i; floor z = 0 and side walls x = 0, x = L, y = 0, y = L (L = 2 R n);
gravity -9.81 z; 5000 timed steps.  Prints particle-steps per second and peak memory.

    python benchmarks/pack.py --n 32 --threads 2 --json
"""

from __future__ import annotations

import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402


def lattice(n: int) -> np.ndarray:
    c = C.R + 2.0 * C.R * np.arange(n, dtype=np.float64)
    x, y, z = np.meshgrid(c, c, c, indexing="ij")
    return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)


def main(argv=None) -> dict:
    p = C.parser(__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=20, help="lattice edge (n^3 spheres; peers: 20, 32, 48)")
    args = p.parse_args(argv)
    import taichi_shotcrete as ts
    from taichi_shotcrete.effects import Gravity
    from taichi_shotcrete.simulation import Simulation

    ts.init(arch=args.arch, precision=args.precision, threads=args.threads)
    n = args.n
    L = 2.0 * C.R * n
    x = C.read_xyzr(args.init) if args.init else lattice(n)
    m = 2.0e-3
    sim = Simulation(C.materials(), ((-m, -m, -m), (L + m, L + m, L + 2 * m)), capacity=len(x),
                     dt=C.DT, skin=C.R, max_neighbors=12, max_walls=5, serial=C.serial_arg(args))
    sim.add_particles(x, C.R, "ball")
    for point, normal in (((0, 0, 0), (0, 0, 1)), ((0, 0, 0), (1, 0, 0)), ((L, 0, 0), (-1, 0, 0)),
                          ((0, 0, 0), (0, 1, 0)), ((0, L, 0), (0, -1, 0))):
        sim.add_wall(ts.Plane(point, normal, "wall"))
    sim.add_force(Gravity((0.0, 0.0, -C.G)))
    return C.run_timed(sim, args.steps or 5000, args, "pack", {"n": n})


if __name__ == "__main__":
    main()
