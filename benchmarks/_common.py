"""Shared set-up of the two benchmark scenes (spec: the peers' benchmark definition).

Physics of both scenes: spheres R = 2.5 mm, 1500 kg/m^3; linear spring-dashpot, kn = 1e5 N/m,
kt = 2/7 kn, friction 0.3, normal restitution 0.5 (dashpot from the damping ratio with
m_eff = m/2 sphere-sphere, m sphere-wall), no tangential damping; dt = 2e-6 s; 50 untimed
warm-up steps, then the timed steps, no output while timing; lists rebuilt after 0.5 R of
travel (skin = R).
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import sys
import time

import numpy as np

R = 2.5e-3
RHO = 1500.0
KN = 1.0e5
KT = 2.0 / 7.0 * KN
MU = 0.3
E_REST = 0.5
DT = 2.0e-6
G = 9.81
BETA = -math.log(E_REST) / math.sqrt(math.pi**2 + math.log(E_REST) ** 2)
WARMUP = 50


def parser(desc: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=desc)
    p.add_argument("--threads", type=int, default=None, help="CPU threads (default: all cores)")
    p.add_argument("--arch", default="cpu", choices=["cpu", "cuda", "gpu", "vulkan"])
    p.add_argument("--precision", default="f64", choices=["f32", "f64"])
    p.add_argument("--steps", type=int, default=None, help="timed steps (default: the scene's)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--dump", default=None, help="write the final state: x y z vx vy vz per line")
    p.add_argument("--init", default=None, help="read the initial state from an x y z r file")
    p.add_argument(
        "--serial",
        default="auto",
        choices=["auto", "on", "off"],
        help="per-step loops in the calling thread (on), in the thread pool (off), or chosen by size",
    )
    p.add_argument(
        "--ranks",
        type=int,
        default=1,
        help="processes, one slab of the box and one serial CPU runtime each (default 1: one process)",
    )
    return p


def materials():
    import taichi_shotcrete as ts

    t = ts.MaterialTable([ts.Material("ball", RHO, 0.0), ts.Material("wall", RHO, 0.0)])
    c = ts.LinearContact(kn=KN, ks=KT, mu=MU, beta=BETA, beta_s=0.0)
    t.set_pair("ball", "ball", c)
    t.set_pair("ball", "wall", c)
    return t


def read_xyzr(path: str) -> np.ndarray:
    return np.loadtxt(path, comments="#")[:, :3]


def run_timed(sim, steps: int, args, scene: str, extra: dict | None = None) -> dict:
    t0 = time.perf_counter()
    sim.step(WARMUP)
    compile_s = time.perf_counter() - t0
    import taichi as ti

    ti.sync()
    t0 = time.perf_counter()
    sim.step(steps)
    ti.sync()
    seconds = time.perf_counter() - t0
    n = sim.state.count
    pp, pw = sim.contacts()
    out = {
        "scene": scene,
        "serial": sim.serial,
        "n_particles": n,
        "steps": steps,
        "seconds": seconds,
        "particle_steps_per_s": n * steps / seconds,
        "contacts_per_particle": (2 * pp + pw) / n,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "warmup_and_compile_s": compile_s,
        "neighbour_builds": sim.nbr.builds,
        "removed": sim.removed_count,
        "kinetic_energy_j": sim.energy()["translational"],
        "threads": args.threads,
        "arch": args.arch,
        "precision": args.precision,
    }
    out.update(extra or {})
    s = sim.state.snapshot() if args.dump else None
    return report(out, args, None if s is None else (s["x"], s["v"]))


def run_slabs_timed(
    build, x, steps: int, args, scene: str, extra: dict | None = None, v=None, axis: int = 0
) -> dict:
    """The same figures as :func:`run_timed` for a run over ``args.ranks`` processes."""
    from taichi_shotcrete.slabs import run_slabs

    if args.arch != "cpu":
        raise SystemExit(
            f"setting '--ranks' = {args.ranks}: runs over slabs use the CPU (got --arch {args.arch})"
        )
    if args.threads not in (None, 1):
        raise SystemExit(
            f"setting '--threads' = {args.threads}: each rank runs one thread (leave --threads out)"
        )
    t0 = time.perf_counter()
    res = run_slabs(
        build,
        [{"x": x, "r": R, "material": "ball", "v": v}],
        steps,
        ranks=args.ranks,
        axis=axis,
        warmup=WARMUP,
        precision=args.precision,
    )
    total_s = time.perf_counter() - t0
    n = len(x)
    a = res["active"] != 0
    m = RHO * 4.0 / 3.0 * math.pi * R**3
    out = {
        "scene": scene,
        "serial": True,
        "n_particles": n,
        "steps": steps,
        "seconds": res["seconds"],
        "particle_steps_per_s": n * steps / res["seconds"],
        "contacts_per_particle": (2 * res["pairs"] + res["wall_contacts"]) / n,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0,
        "peak_rss_mb_note": "the largest rank process",
        "start_compile_and_warmup_s": total_s - res["seconds"],
        "regroups": res["regroups"],
        "ghosts_per_rank": [d["ghosts"] for d in res["ranks"]],
        "removed": int((~a).sum()),
        "kinetic_energy_j": 0.5 * m * float((res["v"][a] ** 2).sum()),
        "threads": 1,
        "ranks": args.ranks,
        "slab_axis": "xyz"[axis],
        "arch": args.arch,
        "precision": args.precision,
    }
    out.update(extra or {})
    return report(out, args, (res["x"], res["v"]))


def report(out: dict, args, final) -> dict:
    """Print the figures (one JSON object with ``--json``) and write ``--dump``."""
    if args.dump:
        np.savetxt(args.dump, np.hstack(final), fmt="%.17g")
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:24s} {v}")
    sys.stdout.flush()
    return out


def serial_arg(args):
    return {"auto": None, "on": True, "off": False}[args.serial]
