"""How the nozzle delivers the jet: exit speed and divergence of one batch, setting by setting.

    python scenes/nozzle_exit.py                                  # quick preset, nozzle_friction -1, 0.1, 0
    python scenes/nozzle_exit.py --default-preset --seeds 2 --vary contraction_angle_deg=4,6,8

Launches one batch (as ``shotcrete run`` does, at ``speed_m_s`` in the pipe) for each value of
``--vary``, runs it for ``--time-ms`` of simulated time (long enough for the batch to pass the
cone, not for the impact), and records each particle's velocity as it first passes the outlet
(``measure.record_exit``, the same record a run's ``exit`` figures are made of).  Writes
OUT/exit.md, OUT/exit.json and OUT/exit.png: per value, the mass-weighted 10th, 50th and 90th
percentiles of the exit speed and of the divergence from the axis, the share of the batch's mass
that left within the time, and when half of it had (mean over seeds, with the median speed's
ci95).  A batch launched at 20 m/s leaves a cone that holds it back much slower: this is where to
see it.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

CHUNK = 250  # steps between looks at the state, as the scene's run loop


def exit_of_one(cfg, seed: int, time_s: float) -> dict:
    """One batch through the nozzle for ``time_s``: its exit figures, the mass share that left and
    when half of the batch's mass had."""
    from taichi_shotcrete.shotcrete import measure
    from taichi_shotcrete.shotcrete.scene import SprayScene

    sc = SprayScene(cfg, seed=seed)
    sc.relax()
    sc.launch()
    n = len(sc.r)
    total = float(sc.mass[:n].sum())
    t_half = None
    while sc.sim.time < time_s:
        sc.sim.step(CHUNK)
        sc._update_bondable()  # as the run loop does: marks what left the nozzle, records its exit
        left = float(sc.mass[:n][np.isfinite(sc.exit_v[:n, 0])].sum())
        if t_half is None and left >= 0.5 * total:
            t_half = float(sc.sim.time)
    fig = measure.exit_figures(sc.exit_v, sc.mass) or {}
    half_ms = None if t_half is None else 1e3 * t_half
    return fig | {"left_share": fig.get("mass_kg", 0.0) / total, "half_left_ms": half_ms}


def main(argv=None) -> int:
    from taichi_shotcrete import runtime
    from taichi_shotcrete.batch.replicates import ci95
    from taichi_shotcrete.cli.common import parse_sets, publish
    from taichi_shotcrete.errors import SettingError
    from taichi_shotcrete.shotcrete import preset

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--vary", default="nozzle_friction=-1,0.1,0", metavar="KEY=V1,V2,...")
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--time-ms", type=float, default=60.0, help="simulated time a batch runs (default 60)")
    p.add_argument("--default-preset", action="store_true", help="the default preset (quick otherwise)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--out", default="outputs/nozzle_exit")
    p.add_argument("--publish", default=None, metavar="DIR")
    args = p.parse_args(argv)
    args.quick = not args.default_preset
    args.argv = ["(scenes/nozzle_exit.py)", *(argv if argv is not None else sys.argv[1:])]
    if args.seeds < 1:
        raise SettingError("--seeds", args.seeds, "an integer >= 1")
    if not 1.0 <= args.time_ms <= 1000.0:
        raise SettingError("--time-ms", args.time_ms, "1 .. 1000 ms")
    key, _, values = args.vary.partition("=")
    values = [v.strip() for v in values.split(",") if v.strip()]
    if not key or not values:
        raise SettingError("--vary", args.vary, "KEY=V1,V2,... (a scene setting and its values)")
    sets = dict(parse_sets(args.set)) | {"spray_mode": "batch"}  # one batch, whatever else is set
    base = preset("quick" if args.quick else "default").with_settings(sets)
    cfgs = [base.with_settings({key: v}) for v in values]  # every value checked before any run
    runtime.init(arch="cpu", threads=1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for v, cfg in zip(values, cfgs):
        runs = [exit_of_one(cfg, s, 1e-3 * args.time_ms) for s in range(1, args.seeds + 1)]
        med, h = ci95([r.get("speed_p50_m_s", np.nan) for r in runs])
        row = {"value": v, "speed_p50_m_s": med, "speed_p50_m_s_ci95": h}
        for k in (
            "speed_p10_m_s",
            "speed_p90_m_s",
            "divergence_p10_deg",
            "divergence_p50_deg",
            "divergence_p90_deg",
        ):
            row[k] = _mean(runs, k)
        for k in ("left_share", "half_left_ms"):
            row[k] = _mean(runs, k)
        row["runs"] = runs
        rows.append(row)
        print(f"{key} = {v}: exit speed {med:.1f} m/s median", file=sys.stderr, flush=True)
    doc = {"vary": key, "seeds": args.seeds, "time_ms": args.time_ms, "speed_m_s": base.speed_m_s}
    doc["rows"] = rows
    (out / "exit.json").write_text(json.dumps(doc, indent=1))
    text = _markdown(doc)
    (out / "exit.md").write_text(text)
    _plot(doc, out / "exit.png")
    print(text)
    publish(args, f"nozzle-exit-{key}", text, [out / "exit.png"])
    return 0


def _mean(runs: list[dict], k: str) -> float:
    return float(np.mean([r[k] if r.get(k) is not None else np.nan for r in runs]))


def _markdown(doc: dict) -> str:
    ci = lambda h: "n/a" if not np.isfinite(h) else f"{h:.1f}"
    L = [
        f"One batch launched at {doc['speed_m_s']:g} m/s in the pipe, {doc['time_ms']:g} ms simulated, "
        f"{doc['seeds']} seed(s) a value; speeds and divergences are mass-weighted percentiles over what "
        "left the outlet (mean over seeds).",
        "",
        f"| {doc['vary']} | exit speed p50 [m/s] +- ci95 | p10 | p90 | divergence p50 [deg] | p90 | "
        "mass left | half left at [ms] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in doc["rows"]:
        L.append(
            f"| {r['value']} | {r['speed_p50_m_s']:.1f} +- {ci(r['speed_p50_m_s_ci95'])} | "
            f"{r['speed_p10_m_s']:.1f} | {r['speed_p90_m_s']:.1f} | {r['divergence_p50_deg']:.1f} | "
            f"{r['divergence_p90_deg']:.1f} | {100 * r['left_share']:.0f} % | {r['half_left_ms']:.1f} |"
        )
    return "\n".join(L) + "\n"


def _plot(doc: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = doc["rows"]
    x = np.arange(len(rows))
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    for a, (k, suf, unit) in zip(ax, (("speed", "_m_s", "m/s"), ("divergence", "_deg", "deg"))):
        mid = np.array([r[f"{k}_p50{suf}"] for r in rows])
        lo = mid - np.array([r[f"{k}_p10{suf}"] for r in rows])
        hi = np.array([r[f"{k}_p90{suf}"] for r in rows]) - mid
        a.errorbar(x, mid, yerr=[lo, hi], fmt="o", capsize=4)
        a.set_xticks(x, [r["value"] for r in rows])
        a.set_xlabel(doc["vary"])
        a.set_ylabel(f"exit {k} [{unit}]")
        a.set_title("median; bars: 10th to 90th percentile", fontsize=9)
        if k == "speed":
            a.axhline(doc["speed_m_s"], color="grey", ls="--", lw=1, label="launch speed")
            a.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
