"""Engine demo: a batch of mortar-sized balls driven through a pipe and a converging nozzle
at 20 m/s into a plane wall, under gravity.

This exercises the engine end to end (cone and plane walls, the two-level grid, gravity,
removal of particles that leave the domain).  Its balls have no cohesion (the parallel bonds
are the shotcrete scene's, ``shotcrete run``), so nearly every ball bounces: it is not the
paper's shotcrete scene.

    python scenes/nozzle_jet.py [--n 1500] [--distance 0.6] [--angle 6] [--out outputs/nozzle_jet]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

import numpy as np


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=1500, help="balls (default 1500)")
    p.add_argument("--distance", type=float, default=0.6, help="nozzle outlet to wall [m] (default 0.6)")
    p.add_argument("--angle", type=float, default=6.0, help="nozzle contraction half angle [deg] (default 6)")
    p.add_argument("--speed", type=float, default=20.0, help="initial speed [m/s] (default 20)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--out", default="outputs/nozzle_jet")
    a = p.parse_args(argv)
    import taichi_shotcrete as ts
    from taichi_shotcrete.effects import Gravity
    from taichi_shotcrete.errors import SettingError
    from taichi_shotcrete.simulation import Simulation

    if not (0 < a.angle < 45):
        raise SettingError("angle", a.angle, "0 < angle < 45 deg (half angle)")
    if not (0.05 <= a.distance <= 3.0):
        raise SettingError("distance", a.distance, "0.05 .. 3.0 m")
    if a.n < 1:
        raise SettingError("n", a.n, "an integer >= 1")
    ts.init(threads=a.threads)
    r_in, r_out = 0.0325, 0.025  # 65 mm inlet, 50 mm outlet
    cone_len = (r_in - r_out) / math.tan(math.radians(a.angle))
    pipe_len = 0.30
    x_cone = -cone_len
    x_pipe = x_cone - pipe_len

    mats = ts.MaterialTable([ts.Material("mortar", 1500.0, 0.0), ts.Material("wall", 2500.0)])
    c = ts.LinearContact(kn=1e5, ks=4e4, mu=0.3, beta=0.5)
    mats.set_pair("mortar", "mortar", c)
    mats.set_pair("mortar", "wall", c)
    side = 0.4
    sim = Simulation(
        mats,
        ((x_pipe - 0.01, -side, -side), (a.distance + 0.02, side, side)),
        capacity=a.n,
        radius_range=(2e-3, 3e-3),
        max_walls=4,
    )
    sim.add_wall(ts.Cone((x_pipe, 0, 0), (1, 0, 0), r_in, r_in, pipe_len, "wall"))
    sim.add_wall(ts.Cone((x_cone, 0, 0), (1, 0, 0), r_in, r_out, cone_len, "wall"))
    sim.add_wall(ts.Plane((a.distance, 0, 0), (-1, 0, 0), "wall"))
    sim.add_force(Gravity((0, 0, -9.81)))

    rng = np.random.default_rng(a.seed)
    # loose jittered lattice inside the pipe (spacing 6.2 mm > largest diameter)
    h = 6.2e-3
    xs = np.arange(x_pipe + 4e-3, x_cone - 4e-3, h)
    ys = np.arange(-r_in + 4e-3, r_in - 4e-3, h)
    g = np.array([(x, y, z) for x in xs for y in ys for z in ys if y * y + z * z < (r_in - 4e-3) ** 2])
    if len(g) < a.n:
        raise SettingError("n", a.n, f"at most {len(g)} balls fit in the {pipe_len} m pipe")
    g = g[np.argsort(-g[:, 0], kind="stable")][: a.n]
    g += rng.uniform(-1e-4, 1e-4, g.shape)
    r = rng.uniform(2e-3, 3e-3, len(g))
    sim.add_particles(g, r, "mortar", v=np.tile([a.speed, 0, 0], (len(g), 1)))
    t_end = (a.distance - x_pipe) / a.speed * 1.5 + 0.02

    def status(s):
        snap = s.state.snapshot()
        act = snap["active"] != 0
        return {"past_nozzle": int((snap["x"][act, 0] > 0).sum()), "removed": s.removed_count}

    t0 = time.perf_counter()
    sim.run(until=t_end, progress=True, status=status)
    wall = time.perf_counter() - t0
    snap = sim.state.snapshot()
    act = snap["active"] != 0
    near = act & (snap["x"][:, 0] > a.distance - 0.02)
    summary = {
        "balls": len(g),
        "simulated_s": sim.time,
        "steps": sim.steps,
        "dt_s": float(sim.dt[None]),
        "removed": sim.removed_count,
        "removed_mass_kg": sim.removed_mass,
        "in_domain": int(act.sum()),
        "mass_kg": float(snap["m"].sum()),
        "near_wall_at_end": int(near.sum()),
        "mean_speed_at_end": float(np.linalg.norm(snap["v"][act], axis=1).mean()) if act.any() else 0.0,
        "cone_length_m": cone_len,
        "wall_time_s": wall,
        "particle_steps_per_s": len(g) * sim.steps / wall,
    }
    os.makedirs(a.out, exist_ok=True)
    with open(os.path.join(a.out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=1)
    for k, v in summary.items():
        print(f"{k:22s} {v}")
    print(f"written: {os.path.join(a.out, 'summary.json')}")
    return summary


if __name__ == "__main__":
    main()
