"""The paper's 8 field-test groups (Table 3) run through the model, beside the field's and
the paper's own PFC3D values (Table 5)."""

from __future__ import annotations

import csv
import math
import statistics
from pathlib import Path

from ..config import package_data
from ..errors import SettingError
from ..shotcrete.feed import fell_off
from ..shotcrete.settings import SprayConfig
from .replicates import ci95

COLUMNS = [
    "group",
    "aggregate_mm",
    "spray_distance_m",
    "contraction_angle_deg",
    "rebound_pct",
    "rebound_pct_ci95",
    "spray_range_mm",
    "spray_range_mm_ci95",
    "measured_rebound_pct",
    "measured_spray_range_mm",
    "paper_rebound_pct",
    "paper_spray_range_mm",
    # added after the columns: the seed-to-seed standard deviation, the seeds a
    # 0.5 pp rebound half-width would need (1.96 sd / 0.5)^2, and the mean wall time
    "rebound_pct_sd",
    "seeds_for_ci95_0p5pp",
    "wall_time_s",
    # the seeds each group ran (more where its spread needs them with --target-ci95)
    "seeds",
    # continuous spraying: the seeds whose deposit fell off the wall (feed.fell_off)
    "seeds_fell_off",
]


DESIGN_COLUMNS = ("aggregate_mm", "spray_distance_m", "contraction_angle_deg")
MEASURED_COLUMNS = ("spray_range_mm", "rebound_pct")
# physical range of each column (inclusive); a value outside is refused with its row and column
COLUMN_RANGES = {
    "group": (0, 10**9),
    "aggregate_mm": (2.0, 50.0),
    "spray_distance_m": (0.1, 3.0),
    "contraction_angle_deg": (1.0, 30.0),
    "spray_range_mm": (0.0, 5000.0),
    "rebound_pct": (0.0, 100.0),
}


def group_config(base: SprayConfig, g: dict) -> SprayConfig:
    """``base`` at one group's design point (aggregate class, spray distance, contraction angle)."""
    return base.with_settings(
        {
            "aggregate_mm": f"{g['aggregate_mm']:g}",
            "spray_distance_m": g["spray_distance_m"],
            "contraction_angle_deg": g["contraction_angle_deg"],
        }
    )


def fitted_config(base: SprayConfig, g: dict, fitted: dict) -> SprayConfig:
    """One group's run at a fit: ``group_config`` with the fitted settings.  The check runs,
    the signature runs without an effect and the borrowed replicates are all built here, so
    that they share store keys (same settings, same seed: the same run)."""
    return group_config(base, g).with_settings(fitted)


def read_groups(path=None, measured: bool = True) -> list[dict]:
    """Rows of a field-data CSV in the schema of the paper's Table 3: group, aggregate_mm,
    spray_distance_m, contraction_angle_deg and (with ``measured``) spray_range_mm,
    rebound_pct.  The package's copy of Table 3 by default.  Without a ``group`` column the
    rows are numbered 1, 2, ...  A missing column, an empty or non-numeric value, a value out
    of its physical range or a repeated group raises a SettingError naming the line and column.
    """
    p = Path(path) if path else package_data("field_tests.csv")
    if not p.exists():
        raise SettingError("--data", str(p), "an existing CSV file")
    need = list(DESIGN_COLUMNS) + (list(MEASURED_COLUMNS) if measured else [])
    with open(p, newline="") as f:
        reader = csv.DictReader(f)
        header = [h.strip() for h in (reader.fieldnames or [])]
        reader.fieldnames = header
        rows = list(reader)
    for c in need:
        if c not in header:
            raise SettingError(
                f"{p.name} column {c}", None, "a column of the header " + ", ".join(["group"] + need)
            )
    if not rows:
        raise SettingError(f"{p.name}", "no rows", "at least one data row")
    out = []
    for k, row in enumerate(rows, start=2):
        rec = {}
        for c in ["group"] + need:
            if c == "group" and "group" not in header:
                rec["group"] = k - 1
                continue
            raw = (row.get(c) or "").strip()
            if raw == "":
                raise SettingError(f"{p.name} line {k} column {c}", None, "a value")
            try:
                v = float(raw)
            except ValueError:
                raise SettingError(f"{p.name} line {k} column {c}", raw, "a number") from None
            lo, hi = COLUMN_RANGES[c]
            if not (lo <= v <= hi):
                raise SettingError(f"{p.name} line {k} column {c}", raw, f"{lo:g} .. {hi:g}")
            rec[c] = int(v) if c == "group" else v
        if any(r["group"] == rec["group"] for r in out):
            raise SettingError(
                f"{p.name} line {k} column group", rec["group"], "a group number not used before"
            )
        out.append(rec)
    return out


def run_field_test(
    base: SprayConfig,
    seeds: int,
    out_dir,
    workers: int = 2,
    arch: str = "cpu",
    log=print,
    dask=None,
    data=None,
    target_ci95_pp: float | None = None,
    max_seeds: int = 64,
    fn=None,
) -> list[dict]:
    """Every group of the field data (the package's Table 3 unless ``data``) x ``seeds``,
    through the batch executor (stored runs in ``out_dir/runs`` are not run again).

    ``target_ci95_pp``: seeds are then added, in rounds, to each group whose rebound's 95 %
    half-width is still above it: its next count is the seeds its measured spread needs,
    n = (t s / target)^2, at most twice its present count (a spread from few seeds is itself
    uncertain) and at most ``max_seeds``; the rounds end when every group meets the target or
    has ``max_seeds``.  The 15 mm groups, whose stones make their rebound scatter several times
    more than the 5 mm groups', get several times their seeds.  Each row says how many it ran."""
    from scipy import stats

    from ..errors import SettingError
    from ..shotcrete.job import run_spray
    from .executor import Job, run_jobs

    fn = fn or run_spray
    if target_ci95_pp is not None and not target_ci95_pp > 0:
        raise SettingError("--target-ci95", target_ci95_pp, "a half-width > 0 [pp]")
    if target_ci95_pp is not None and not (isinstance(max_seeds, int) and max_seeds >= max(seeds, 2)):
        raise SettingError(
            "--max-seeds", max_seeds, f"an integer >= {max(seeds, 2)} (the starting seeds, and 2)"
        )
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    groups = read_groups(data)
    paper = {g["group"]: g for g in read_groups(package_data("paper_simulation.csv"))}
    n_g = {g["group"]: seeds for g in groups}
    results: dict = {}
    for rnd in range(1, 100):
        jobs = []
        for g in groups:
            cfg = group_config(base, g)
            for s in range(1, n_g[g["group"]] + 1):
                if (g["group"], s) not in results:
                    jobs.append(Job(cfg.as_dict(), s, arch, tag={"group": g["group"]}))
        label = "field-test runs" + (f", round {rnd}" if rnd > 1 else "")
        res = run_jobs(jobs, out_dir / "runs", workers=workers, dask=dask, log=log, label=label, fn=fn)
        results |= {(j.tag["group"], j.seed): r for j, r in zip(jobs, res)}
        if target_ci95_pp is None:
            break
        grow = {}
        for g in groups:
            k = n_g[g["group"]]
            v = [results[(g["group"], s)]["rebound_pct"] for s in range(1, k + 1)]
            h = ci95(v)[1] if k >= 2 else math.inf
            if h <= target_ci95_pp or k >= max_seeds:
                continue
            sd = statistics.stdev(v) if k >= 2 else 0.0
            need = math.ceil((stats.t.ppf(0.975, max(k - 1, 1)) * sd / target_ci95_pp) ** 2)
            grow[g["group"]] = min(max(need, k + 1), 2 * k, max_seeds)
        if not grow:
            break
        log(
            f"field-test: rebound ci95 above {target_ci95_pp:g} pp in group(s) "
            + ", ".join(f"{gid} ({n_g[gid]} -> {n} seeds)" for gid, n in grow.items())
        )
        n_g |= grow
    rows = []
    for g in groups:
        k = n_g[g["group"]]
        runs = [results[(g["group"], s)] for s in range(1, k + 1)]
        rb, rb_h = ci95([r["rebound_pct"] for r in runs])
        sd = statistics.stdev([r["rebound_pct"] for r in runs]) if len(runs) > 1 else float("nan")
        sr, sr_h = ci95([r["spray_range_mm"] for r in runs])
        pg = paper.get(g["group"], {"rebound_pct": float("nan"), "spray_range_mm": float("nan")})
        rows.append(
            {
                "group": g["group"],
                "aggregate_mm": g["aggregate_mm"],
                "spray_distance_m": g["spray_distance_m"],
                "contraction_angle_deg": g["contraction_angle_deg"],
                "rebound_pct": rb,
                "rebound_pct_ci95": rb_h,
                "spray_range_mm": sr,
                "spray_range_mm_ci95": sr_h,
                "measured_rebound_pct": g["rebound_pct"],
                "measured_spray_range_mm": g["spray_range_mm"],
                "paper_rebound_pct": pg["rebound_pct"],
                "paper_spray_range_mm": pg["spray_range_mm"],
                "rebound_pct_sd": sd,
                "seeds_for_ci95_0p5pp": (math.ceil((1.96 * sd / 0.5) ** 2) if math.isfinite(sd) else ""),
                "wall_time_s": sum(r["wall_time_s"] for r in runs) / len(runs),
                "seeds": k,
                "seeds_fell_off": sum(fell_off(r.get("continuous") or {}) for r in runs),
            }
        )
    with open(out_dir / "field_test.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.4g}" if isinstance(v, float) else v) for k, v in r.items()})
    plot(rows, out_dir / "field_test.png", seeds if len(set(n_g.values())) == 1 else "per-group")
    return rows


def plot(rows: list[dict], path, seeds: int | str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    g = np.array([r["group"] for r in rows])
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for ax, key, unit in (
        (axes[0], "rebound_pct", "rebound rate [%]"),
        (axes[1], "spray_range_mm", "spray range [mm]"),
    ):
        meas = "measured_" + key.replace("_pct", "_pct").replace("spray_range_mm", "spray_range_mm")
        ax.errorbar(
            g,
            [r[key] for r in rows],
            yerr=[0 if not np.isfinite(r[key + "_ci95"]) else r[key + "_ci95"] for r in rows],
            fmt="o-",
            capsize=3,
            label=f"this model (mean, 95 % CI over {seeds} seeds)"
            if isinstance(seeds, int)
            else "this model (mean, 95 % CI over each group's seeds, field_test.csv)",
        )
        ax.plot(g, [r[meas] for r in rows], "s--", label="field test (Table 3)")
        ax.plot(g, [r["paper_" + key] for r in rows], "^:", label="paper's PFC3D (Table 5)")
        ax.set_xlabel("group")
        ax.set_ylabel(unit)
        ax.set_xticks(g)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    labels = [
        f"{r['aggregate_mm']:g} mm, {r['spray_distance_m']:g} m, {r['contraction_angle_deg']:g}°"
        for r in rows
    ]
    fig.suptitle("Field-test groups: " + "; ".join(f"{k + 1}: {s}" for k, s in enumerate(labels)), fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
