"""Benchmark scene "spray": the real spraying scene (``taichi_shotcrete.shotcrete``), timed.

Unlike ``pack.py`` and ``jet.py`` (the peers' shared definitions), this is the work users pay
for: the shotcrete scene at a preset (``--preset quick|default``) for one aggregate size
(``--aggregate-mm``), ``--seeds`` runs one after another in this process (the first compiles;
its compile time is reported apart and left out of the rates).  Each run goes until a fixed
simulated time (``--sim-time-s``: the stop rule is held off, so runs of different code compare
step for step) or, with ``--sim-time-s 0``, until the scene's own stop rule ends it.

What it reports (``--json``: one JSON object, also written to ``--out``):

* ``particle_steps_per_s``: active particles x steps over the seconds spent stepping (the
  scene's ``Simulation.step`` calls), ``steps_per_s``, and the host's share (the run loop's
  snapshots, classification, bond bookkeeping between the calls);
* the same split by phase: *compile* (the first ``step`` call: a new ``Simulation`` compiles its
  kernels there, in every run), *relax* (the rest of the batch's relaxation before the launch;
  its own kernels, the checks', compile at their first calls there too), then a chunk of 250
  steps is *flight* until the first particle has come within 2 r_max of the wall, *impact* while
  anything still flies at it, *deposit* after;
* neighbour-list builds, intact bonds per active particle at the end, peak memory;
* the rebound (mass, eq. 1) of each run, and the **cost of an answer**: the seeds a group needs
  for a rebound ci95 of 0.5 pp, n = (t s / 0.5)^2 from the measured seed spread s (Student's t at
  the runs' degrees of freedom), times the mean run's core-seconds.

    python benchmarks/spray.py --preset quick --aggregate-mm 15 --seeds 2 --json
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))

CI_TARGET_PP = 0.5


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--preset", choices=("quick", "default"), default="quick")
    p.add_argument("--aggregate-mm", type=float, default=15.0, help="aggregate size (default 15)")
    p.add_argument("--seeds", type=int, default=2, help="runs, seeds 1..N (default 2; >= 2 for the cost)")
    p.add_argument(
        "--sim-time-s",
        type=float,
        default=0.1,
        help="simulated time of every run, the stop rule held off (default 0.1); 0: the scene's stop rule",
    )
    p.add_argument("--threads", type=int, default=1, help="CPU threads (default 1: one core)")
    p.add_argument("--arch", default="cpu", choices=["cpu", "cuda", "gpu", "vulkan"])
    p.add_argument(
        "--params",
        default=None,
        metavar="NAME|FILE",
        help="a parameter set applied before --set, as shotcrete run --params (e.g. impact-bonds)",
    )
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a scene setting")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--out", default=None, help="also write the JSON object to this file")
    return p


class _Probe:
    """Times the scene's ``Simulation.step`` calls and sorts each chunk into a phase, from the
    positions and velocities the run loop hands to ``measure.towards_wall`` after each chunk."""

    PHASES = ("compile", "relax", "flight", "impact", "deposit")

    def __init__(self, scene) -> None:
        self.scene = scene
        self.sim = scene.sim
        self.step_s = 0.0
        self.pending = [0.0, 0]  # seconds and steps stepped since the last chunk was sorted
        self.by_phase = {p: {"seconds": 0.0, "steps": 0, "particle_steps": 0.0} for p in self.PHASES}
        self.arrived = False
        self._orig = self.sim.step
        self.sim.step = self._step

    def _step(self, n=1):
        t0 = time.perf_counter()
        out = self._orig(n)
        dt = time.perf_counter() - t0
        self.step_s += dt
        first = self.by_phase["compile"]["steps"] == 0
        if first or not self.scene.launched:  # the first call (it compiles), the relaxation
            ph = self.by_phase["compile" if first else "relax"]
            ph["seconds"] += dt
            ph["steps"] += n
            ph["particle_steps"] += float(n) * int(self.sim.state.count)
        else:
            self.pending[0] += dt
            self.pending[1] += n
        return out

    def chunk(self, x, v, act, incoming) -> None:
        dt, n = self.pending
        if n == 0:
            return
        self.pending = [0.0, 0]
        n_act = int(act.sum())
        if not self.arrived:
            D = self.scene.geometry.spray_distance
            near = act & (x[:, 0] >= D - 2 * float(self.scene.r.max()))
            self.arrived = bool(near.any())
        phase = "flight" if not self.arrived else ("impact" if incoming.any() else "deposit")
        ph = self.by_phase[phase]
        ph["seconds"] += dt
        ph["steps"] += n
        ph["particle_steps"] += float(n) * n_act


def run_one(cfg, seed: int) -> dict:
    from taichi_shotcrete.shotcrete import measure
    from taichi_shotcrete.shotcrete import scene as scene_mod

    t0 = time.perf_counter()
    sc = scene_mod.SprayScene(cfg, seed)
    probe = _Probe(sc)
    orig = measure.towards_wall

    def towards_wall(scene, x, v, active):
        inc = orig(scene, x, v, active)
        if scene is sc:
            probe.chunk(x, v, active != 0, inc)
        return inc

    scene_mod.measure.towards_wall = towards_wall
    try:
        res = sc.run()
    finally:
        scene_mod.measure.towards_wall = orig
    wall = time.perf_counter() - t0
    ps = sum(p["particle_steps"] for p in probe.by_phase.values())
    timed = sum(p["seconds"] for p in probe.by_phase.values())
    counts = sc.sim.bond_store.counts() if getattr(sc.sim, "bond_store", None) is not None else {}
    n_act = int((sc.sim.state.snapshot()["active"] != 0).sum())
    return {
        "seed": seed,
        "wall_s": wall,
        "step_s": probe.step_s,
        "host_s": wall - probe.step_s,
        "steps": int(sc.sim.steps),
        "sim_time_s": float(sc.sim.time),
        "particles": int(len(sc.r)),
        "particle_steps": ps,
        "particle_steps_per_s": ps / timed if timed > 0 else math.nan,
        "phases": {
            k: {
                "seconds": p["seconds"],
                "steps": p["steps"],
                "particle_steps_per_s": p["particle_steps"] / p["seconds"] if p["seconds"] > 0 else None,
            }
            for k, p in probe.by_phase.items()
        },
        "neighbour_builds": int(sc.sim.nbr.builds),
        "bonds_per_particle": counts.get("intact", 0) / max(n_act, 1),
        "rebound_pct": float(res["rebound_pct"]),
        "stop_reason": res.get("stop_reason"),
    }


def answer_cost(rebounds: list, core_s: float) -> dict:
    """Seeds for a rebound ci95 of ``CI_TARGET_PP`` from the runs' spread, and their core-seconds."""
    n = len(rebounds)
    if n < 2:
        return {"seed_sd_pp": None, "seeds_for_ci95_0p5": None, "core_s_for_ci95_0p5": None}
    from scipy.stats import t

    sd = float(np.std(rebounds, ddof=1))
    need = math.ceil((t.ppf(0.975, n - 1) * sd / CI_TARGET_PP) ** 2) if sd > 0 else 1
    return {"seed_sd_pp": sd, "seeds_for_ci95_0p5": need, "core_s_for_ci95_0p5": need * core_s}


def main(argv=None) -> dict:
    args = parser().parse_args(argv)
    from taichi_shotcrete import runtime
    from taichi_shotcrete.cli.common import parse_sets, preset_with_params
    from taichi_shotcrete.errors import SettingError

    if args.seeds < 1:
        raise SettingError("--seeds", args.seeds, "an integer >= 1")
    if not (args.sim_time_s == 0 or 0.01 <= args.sim_time_s <= 5.0):
        raise SettingError("--sim-time-s", args.sim_time_s, "0 (the stop rule) or 0.01 .. 5 s")
    sets = {"aggregate_mm": args.aggregate_mm}
    if args.sim_time_s > 0:  # the rest rule checked only after settle_s = 5 s: never before the cap
        sets |= {"stop_rule": "rest", "settle_s": 5.0, "max_time_s": args.sim_time_s}
    sets |= dict(parse_sets(args.set))
    base = preset_with_params(argparse.Namespace(quick=args.preset == "quick", params=args.params))
    cfg = base.with_settings(sets)  # bad settings are named before any work
    runtime.init(arch=args.arch, threads=args.threads)
    runs = []
    for seed in range(1, args.seeds + 1):
        r = run_one(cfg, seed)
        runs.append(r)
        print(
            f"spray: seed {seed}: {r['steps']} steps, {r['sim_time_s']:.3f} s simulated, "
            f"{r['particle_steps_per_s'] / 1e6:.2f} M particle-steps/s, rebound {r['rebound_pct']:.2f} %, "
            f"wall {r['wall_s']:.1f} s",
            file=sys.stderr,
            flush=True,
        )
    timed = runs[1:] if len(runs) > 1 else runs  # the first run compiles
    step_s = sum(r["step_s"] for r in timed)
    ps = sum(r["particle_steps"] for r in timed)
    cores = args.threads if args.arch == "cpu" else 1
    mean_wall = float(np.mean([r["wall_s"] for r in timed]))
    phases = {}
    for k in _Probe.PHASES:
        s = sum(r["phases"][k]["seconds"] for r in timed)
        p = sum((r["phases"][k]["particle_steps_per_s"] or 0.0) * r["phases"][k]["seconds"] for r in timed)
        phases[k] = {"seconds": s, "particle_steps_per_s": p / s if s > 0 else None}
    out = {
        "scene": "spray",
        "preset": args.preset,
        "aggregate_mm": args.aggregate_mm,
        "sim_time_s": args.sim_time_s,
        "seeds": args.seeds,
        "threads": args.threads,
        "arch": args.arch,
        "params": args.params,
        "settings": [f"{k}={v}" for k, v in parse_sets(args.set).items()],
        "particles": runs[0]["particles"],
        "steps": int(np.mean([r["steps"] for r in timed])),
        "particle_steps_per_s": ps / step_s if step_s > 0 else math.nan,
        "steps_per_s": sum(r["steps"] for r in timed) / step_s if step_s > 0 else math.nan,
        "host_share": sum(r["host_s"] for r in timed) / sum(r["wall_s"] for r in timed),
        "first_run_extra_s": runs[0]["wall_s"] - mean_wall if len(runs) > 1 else None,
        "phases": phases,
        "neighbour_builds": int(np.mean([r["neighbour_builds"] for r in timed])),
        "bonds_per_particle": float(np.mean([r["bonds_per_particle"] for r in timed])),
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "run_wall_s": mean_wall,
        "rebound_pct": [r["rebound_pct"] for r in runs],
        **answer_cost([r["rebound_pct"] for r in runs], mean_wall * cores),
        "runs": runs,
    }
    text = json.dumps(out, default=float)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")
    if args.json:
        print(text)
    else:
        print(
            f"spray {args.preset} {args.aggregate_mm:g} mm: {out['particle_steps_per_s'] / 1e6:.2f} M "
            f"particle-steps/s, {out['steps_per_s']:.0f} steps/s, host {100 * out['host_share']:.0f} %, "
            f"seed sd {out['seed_sd_pp']} pp -> {out['seeds_for_ci95_0p5']} seeds, "
            f"{out['core_s_for_ci95_0p5']} core-s for ci95 0.5 pp"
        )
    return out


if __name__ == "__main__":
    main()
