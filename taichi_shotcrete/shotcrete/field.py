"""The paper's 8 field-test groups (Table 3) run through the model, beside the field's and
the paper's own PFC3D values (Table 5)."""

from __future__ import annotations

import csv
import json
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from ..config import package_data
from ..errors import SettingError
from .replicates import _worker, ci95, stamp_runs
from .settings import SprayConfig

COLUMNS = ["group", "aggregate_mm", "spray_distance_m", "contraction_angle_deg", "rebound_pct",
           "rebound_pct_ci95", "spray_range_mm", "spray_range_mm_ci95", "measured_rebound_pct",
           "measured_spray_range_mm", "paper_rebound_pct", "paper_spray_range_mm"]


def read_groups(path=None) -> list[dict]:
    """Rows of a field-test CSV (group, aggregate_mm, spray_distance_m, contraction_angle_deg,
    spray_range_mm, rebound_pct); the package's copy of Table 3 by default."""
    p = Path(path) if path else package_data("field_tests.csv")
    need = ["group", "aggregate_mm", "spray_distance_m", "contraction_angle_deg", "spray_range_mm", "rebound_pct"]
    with open(p, newline="") as f:
        rows = list(csv.DictReader(f))
    out = []
    for k, row in enumerate(rows, start=2):
        for c in need:
            if c not in row or row[c] in (None, ""):
                raise SettingError(f"{p.name} line {k} column {c}", row.get(c), "a value")
            try:
                float(row[c])
            except ValueError:
                raise SettingError(f"{p.name} line {k} column {c}", row[c], "a number") from None
        out.append({c: float(row[c]) for c in need} | {"group": int(float(row["group"]))})
    return out


def run_field_test(base: SprayConfig, seeds: int, out_dir, workers: int = 2, arch: str = "cpu",
                   log=print) -> list[dict]:
    out_dir = Path(out_dir)
    groups = read_groups()
    paper = {g["group"]: g for g in read_groups(package_data("paper_simulation.csv"))}
    jobs = []
    cfgs = {}
    for g in groups:
        agg = g["aggregate_mm"]
        cfg = base.with_settings({"aggregate_mm": f"{agg:g}", "spray_distance_m": g["spray_distance_m"],
                                  "contraction_angle_deg": g["contraction_angle_deg"]})
        cfgs[g["group"]] = cfg
        gdir = out_dir / "groups" / f"group_{g['group']}" / "runs"
        stamp_runs(gdir, cfg, arch, out_dir)
        for s in range(1, seeds + 1):
            jobs.append((g["group"], s, gdir / f"seed_{s}.json"))
    results: dict[tuple[int, int], dict] = {}
    todo = []
    for grp, s, p in jobs:
        if p.exists():
            results[(grp, s)] = json.loads(p.read_text())
        else:
            todo.append((grp, s, p))
    t0 = time.perf_counter()
    if todo:
        import multiprocessing as mp

        with ProcessPoolExecutor(max_workers=max(1, min(workers, len(todo))), mp_context=mp.get_context("spawn")) as ex:
            futs = {ex.submit(_worker, cfgs[grp].as_dict(), s, arch, str(p)): (grp, s) for grp, s, p in todo}
            for f in as_completed(futs):
                grp, s = futs[f]
                results[(grp, s)] = f.result()
                running = sum(1 for x in futs if not x.done())
                log(f"  runs done {len(results)}/{len(jobs)}, running or left {running}; group {grp} seed {s}: "
                    f"rebound {results[(grp, s)]['rebound_pct']:.2f} %; {time.perf_counter() - t0:.0f} s elapsed")
    rows = []
    for g in groups:
        runs = [results[(g["group"], s)] for s in range(1, seeds + 1)]
        rb, rb_h = ci95([r["rebound_pct"] for r in runs])
        sr, sr_h = ci95([r["spray_range_mm"] for r in runs])
        pg = paper[g["group"]]
        rows.append({
            "group": g["group"], "aggregate_mm": g["aggregate_mm"], "spray_distance_m": g["spray_distance_m"],
            "contraction_angle_deg": g["contraction_angle_deg"], "rebound_pct": rb, "rebound_pct_ci95": rb_h,
            "spray_range_mm": sr, "spray_range_mm_ci95": sr_h, "measured_rebound_pct": g["rebound_pct"],
            "measured_spray_range_mm": g["spray_range_mm"], "paper_rebound_pct": pg["rebound_pct"],
            "paper_spray_range_mm": pg["spray_range_mm"],
            "wall_time_s": sum(r["wall_time_s"] for r in runs) / len(runs),
        })
    with open(out_dir / "field_test.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.4g}" if isinstance(v, float) else v) for k, v in r.items()})
    plot(rows, out_dir / "field_test.png", seeds)
    return rows


def plot(rows: list[dict], path, seeds: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    g = np.array([r["group"] for r in rows])
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for ax, key, unit in ((axes[0], "rebound_pct", "rebound rate [%]"), (axes[1], "spray_range_mm", "spray range [mm]")):
        meas = "measured_" + key.replace("_pct", "_pct").replace("spray_range_mm", "spray_range_mm")
        ax.errorbar(g, [r[key] for r in rows], yerr=[0 if not np.isfinite(r[key + "_ci95"]) else r[key + "_ci95"]
                                                      for r in rows], fmt="o-", capsize=3,
                    label=f"this model (mean, 95 % CI over {seeds} seeds)")
        ax.plot(g, [r[meas] for r in rows], "s--", label="field test (Table 3)")
        ax.plot(g, [r["paper_" + key] for r in rows], "^:", label="paper's PFC3D (Table 5)")
        ax.set_xlabel("group")
        ax.set_ylabel(unit)
        ax.set_xticks(g)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    labels = [f"{r['aggregate_mm']:g} mm, {r['spray_distance_m']:g} m, {r['contraction_angle_deg']:g}°" for r in rows]
    fig.suptitle("Field-test groups: " + "; ".join(f"{k + 1}: {s}" for k, s in enumerate(labels)), fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
