"""The paper's parameter studies (Tables 7 and 8, Figures 11 and 12).

* ``distance``: spray distance 0.6, 0.7, ..., 1.2 m at a contraction angle of 6 deg;
* ``angle``: contraction angle 4, 5, 6, 7, 8 deg at a spray distance of 1.0 m;

each for the aggregate classes 5-11, 11-17 and 17-25 mm, 90 deg spray angle, 20 m/s, with the
calibrated settings (``--params fitted.toml``).  Per class, the best setting is the one with
the lowest mean rebound; its uncertainty is the bootstrap over seeds: the seeds of every
point are resampled 2000 times and the share of resamples in which each setting is the best
is reported (``p_best``), with the settings whose rebound is not distinguishable from the
best (95 % CI of the difference, Welch, contains 0).  Whether the rebound has a U shape over
the distance is judged by the curvature of a quadratic fit and its bootstrap 95 % interval.
``decided`` is false when every setting is indistinguishable from the best (then agreeing
with the paper says nothing).  As the seeds are the same packings at every setting (common
random numbers), ``paired_trend`` also fits each seed's curve on its own: slope and
curvature per seed, their mean and 95 % CI over the seeds (``rising`` / ``falling`` when
the slope's CI excludes 0).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from ..errors import SettingError
from ..shotcrete.settings import SprayConfig
from .executor import Job, run_jobs
from .replicates import ci95

CLASSES = ("5-11", "11-17", "17-25")
STUDIES = {
    "distance": {
        "setting": "spray_distance_m",
        "values": [0.6, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2],
        "fixed": {"contraction_angle_deg": 6.0},
        "unit": "m",
        "label": "spray distance [m]",
        "paper_best": {"5-11": [0.9], "11-17": [1.0], "17-25": [1.0]},
        "table": "Table 7, Figure 11",
    },
    "angle": {
        "setting": "contraction_angle_deg",
        "values": [4.0, 5.0, 6.0, 7.0, 8.0],
        "fixed": {"spray_distance_m": 1.0},
        "unit": "deg",
        "label": "contraction angle [deg]",
        "paper_best": {"5-11": [7.0, 8.0], "11-17": [7.0, 8.0], "17-25": [5.0]},
        "table": "Table 8, Figure 12",
    },
}


def _bootstrap_best(vals: list[np.ndarray], rng: np.random.Generator, n: int = 2000) -> np.ndarray:
    counts = np.zeros(len(vals))
    for _ in range(n):
        means = [v[rng.integers(0, len(v), len(v))].mean() for v in vals]
        counts[int(np.argmin(means))] += 1
    return counts / n


def _curvature(x: np.ndarray, vals: list[np.ndarray], rng: np.random.Generator, n: int = 2000) -> dict:
    """Quadratic fit of the mean rebound over x; curvature (coefficient of x^2), its
    bootstrap 95 % interval and the vertex."""
    means = np.array([v.mean() for v in vals])
    c = np.polyfit(x, means, 2)
    boots = []
    for _ in range(n):
        m = np.array([v[rng.integers(0, len(v), len(v))].mean() for v in vals])
        boots.append(np.polyfit(x, m, 2)[0])
    lo, hi = np.percentile(boots, [2.5, 97.5])
    vertex = float(-c[1] / (2 * c[0])) if c[0] != 0 else math.nan
    return {
        "curvature": float(c[0]),
        "curvature_ci95": [float(lo), float(hi)],
        "vertex": vertex,
        "u_shaped": bool(lo > 0 and x.min() < vertex < x.max()),
    }


def _paired_trend(x: np.ndarray, vals: list[np.ndarray]) -> dict:
    """The trend over x seed by seed: every point's seed s is the same packing (common random
    numbers), so the slope (linear fit) and the curvature (quadratic fit) of each seed's
    curve are computed and their mean and 95 % CI taken over the seeds."""
    n = min(len(v) for v in vals)
    curves = np.array([v[:n] for v in vals]).T  # (seeds, points)
    slopes = np.array([np.polyfit(x, c, 1)[0] for c in curves])
    curv = np.array(
        [np.polyfit(x, c, 2)[0] if len(x) >= 3 else math.nan for c in curves]
    )  # 3 points at least
    sl, sl_h = ci95(slopes)
    cv, cv_h = ci95(curv)
    return {
        "slope": sl,
        "slope_ci95": sl_h,
        "slope_per_seed": slopes.tolist(),
        "curvature": cv,
        "curvature_ci95": cv_h,
        "curvature_per_seed": curv.tolist(),
        "rising": bool(np.isfinite(sl_h) and sl - sl_h > 0),
        "falling": bool(np.isfinite(sl_h) and sl + sl_h < 0),
    }


def run_sweep(
    study: str,
    base: SprayConfig,
    out_dir,
    seeds: int = 3,
    classes=CLASSES,
    values=None,
    workers: int = 2,
    dask=None,
    arch: str = "cpu",
    log=print,
    store=None,
) -> dict:
    """Run a study (``store``: folder of stored runs, default ``OUT_DIR/runs``)."""
    if study not in STUDIES:
        from ..materials import did_you_mean

        raise SettingError("STUDY", study, " or ".join(STUDIES), did_you_mean(study, STUDIES))
    if seeds < 2:
        raise SettingError(
            "--seeds", seeds, "an integer >= 2 (the best setting's uncertainty needs replicates)"
        )
    spec = STUDIES[study]
    values = [float(v) for v in (values or spec["values"])]
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cfgs = {}
    for cls in classes:
        for v in values:
            cfgs[(cls, v)] = base.with_settings({"aggregate_mm": cls, spec["setting"]: v} | spec["fixed"])
    jobs = [
        Job(cfgs[(cls, v)].as_dict(), s, arch, tag={"class": cls, spec["setting"]: v})
        for cls in classes
        for v in values
        for s in range(1, seeds + 1)
    ]
    log(
        f"sweep {study}: {len(classes)} classes x {len(values)} values x {seeds} seeds = {len(jobs)} runs "
        f"-> {out_dir}"
    )
    res = run_jobs(
        jobs,
        Path(store) if store else out_dir / "runs",
        workers=workers,
        dask=dask,
        log=log,
        label=f"sweep {study}",
    )
    runs: dict = {}
    for j, r in zip(jobs, res):
        runs.setdefault((j.tag["class"], j.tag[spec["setting"]]), []).append(r)
    rows, best = [], {}
    rng = np.random.default_rng(0)
    for cls in classes:
        rb_vals = []
        for v in values:
            rr = runs[(cls, v)]
            rb, rb_h = ci95([r["rebound_pct"] for r in rr])
            sr, sr_h = ci95([r["spray_range_mm"] for r in rr])
            rows.append(
                {
                    "aggregate_class_mm": cls,
                    spec["setting"]: v,
                    **{k: v2 for k, v2 in spec["fixed"].items()},
                    "rebound_pct": rb,
                    "rebound_pct_ci95": rb_h,
                    "spray_range_mm": sr,
                    "spray_range_mm_ci95": sr_h,
                    "seeds": len(rr),
                    "particles": int(np.mean([r["particles"] for r in rr])),
                }
            )
            rb_vals.append(np.array([r["rebound_pct"] for r in rr]))
        means = np.array([v.mean() for v in rb_vals])
        k = int(np.argmin(means))
        p_best = _bootstrap_best(rb_vals, rng)
        from scipy import stats

        near = []
        for i, v in enumerate(values):
            if i == k:
                near.append(v)
                continue
            a, b = rb_vals[i], rb_vals[k]
            t = stats.ttest_ind(a, b, equal_var=False)
            if not (t.pvalue < 0.05):
                near.append(v)
        paper = spec["paper_best"].get(cls)
        best[cls] = {
            "best": values[k],
            "rebound_pct": float(means[k]),
            "rebound_pct_ci95": ci95(rb_vals[k])[1],
            "p_best": {f"{v:g}": float(p) for v, p in zip(values, p_best)},
            "not_distinguishable_from_best": near,
            "decided": len(near) < len(values),
            "paper_best": paper,
            "paired_trend": _paired_trend(np.array(values), rb_vals),
            "agrees_with_paper": bool(
                paper is not None and any(abs(v - p) < 1e-9 for v in near for p in paper)
            ),
        }
        if study == "distance":
            best[cls]["shape"] = _curvature(np.array(values), rb_vals, rng)
    per_seed = [
        {
            "aggregate_class_mm": j.tag["class"],
            spec["setting"]: j.tag[spec["setting"]],
            "seed": j.seed,
            "rebound_pct": r["rebound_pct"],
            "spray_range_mm": r["spray_range_mm"],
        }
        for j, r in zip(jobs, res)
    ]
    summary = {
        "study": study,
        "table": spec["table"],
        "setting": spec["setting"],
        "values": values,
        "fixed": spec["fixed"],
        "seeds": seeds,
        "classes": list(classes),
        "best": best,
        "rows": rows,
        "per_seed": per_seed,
        "settings": {k: v for k, v in base.as_dict().items()},
    }
    name = f"sweep_{study}"
    with open(out_dir / f"{name}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.4g}" if isinstance(v, float) else v) for k, v in r.items()})
    (out_dir / f"{name}.json").write_text(json.dumps(summary, indent=1, default=float))
    (out_dir / f"{name}.md").write_text(sweep_markdown(summary))
    plot_sweep(summary, out_dir / f"{name}.png")
    return summary


def sweep_markdown(summary: dict) -> str:
    """The study as Markdown: rebound and range (mean +- 95 % CI half-width) per class and
    setting, then the best setting per class beside the paper's, and the U-shape test."""
    spec = STUDIES[summary["study"]]
    key, unit = summary["setting"], spec["unit"]
    pm = lambda m, h, nd=2: f"{m:.{nd}f} ± {h:.{nd}f}" if np.isfinite(h) else f"{m:.{nd}f}"
    fixed = ", ".join(f"{k} = {v:g}" for k, v in summary["fixed"].items())
    out = [
        f"# {spec['table']}: {spec['label'].split(' [')[0]} ({fixed}; {summary['seeds']} seeds)",
        "",
        f"| class [mm] | {spec['label']} | rebound % (± 95 % CI) | range mm (± 95 % CI) | seeds |",
        "|---|---|---|---|---|",
    ]
    for r in summary["rows"]:
        out.append(
            f"| {r['aggregate_class_mm']} | {r[key]:g} | {pm(r['rebound_pct'], r['rebound_pct_ci95'])} | "
            f"{pm(r['spray_range_mm'], r['spray_range_mm_ci95'], 0)} | {r['seeds']} |"
        )
    shape = summary["study"] == "distance"
    out += [
        "",
        "| class [mm] | lowest mean rebound at | share of bootstrap resamples | not distinguishable "
        "(Welch, 5 %) | paper's best | agrees | slope per seed [%/"
        + unit
        + "] (mean ± 95 % CI) |"
        + (" U shape (curvature 95 % CI, vertex) |" if shape else ""),
        "|---|---|---|---|---|---|---|" + ("---|" if shape else ""),
    ]
    for cls in summary["classes"]:
        b = summary["best"][cls]
        line = f"| {cls} | {b['best']:g} {unit} | {b['p_best'][format(b['best'], 'g')]:.2f} | "
        line += (
            ", ".join(f"{v:g}" for v in b["not_distinguishable_from_best"])
            + " | "
            + ("/".join(f"{v:g}" for v in b["paper_best"]) if b["paper_best"] else "-")
            + " | "
            + (
                ("yes" if b["agrees_with_paper"] else "no")
                if b["decided"]
                else "undecided (all within the spread)"
            )
            + " | "
        )
        tr = b["paired_trend"]
        line += (
            ", ".join(f"{v:+.3g}" for v in tr["slope_per_seed"])
            + f" ({tr['slope']:+.3g} ± {tr['slope_ci95']:.3g}"
            + ("; rising" if tr["rising"] else "; falling" if tr["falling"] else "")
            + ") |"
        )
        if shape:
            c = b["shape"]
            line += (
                f" {'yes' if c['u_shaped'] else 'no'} ([{c['curvature_ci95'][0]:.3g}, "
                f"{c['curvature_ci95'][1]:.3g}], "
                f"{c['vertex']:.2f} {unit}) |"
            )
        out.append(line)
    return "\n".join(out) + "\n"


def plot_sweep(summary: dict, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    spec = STUDIES[summary["study"]]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    key_x = summary["setting"]
    for ci, cls in enumerate(summary["classes"]):
        color = f"C{ci}"
        rr = [r for r in summary["rows"] if r["aggregate_class_mm"] == cls]
        x = [r[key_x] for r in rr]
        for ax, key in ((axes[0], "rebound_pct"), (axes[1], "spray_range_mm")):
            ax.errorbar(
                x,
                [r[key] for r in rr],
                yerr=[r[key + "_ci95"] if np.isfinite(r[key + "_ci95"]) else 0 for r in rr],
                fmt="o-",
                capsize=3,
                color=color,
                label=f"{cls} mm",
            )
            # each seed's own curve (the same packing at every setting): thin dotted lines
            ps = [p for p in summary.get("per_seed", []) if p["aggregate_class_mm"] == cls]
            for sd in sorted({p["seed"] for p in ps}):
                q = sorted((p[key_x], p[key]) for p in ps if p["seed"] == sd)
                ax.plot([a for a, _ in q], [b for _, b in q], ":", color=color, lw=1, alpha=0.6)
        b = summary["best"][cls]
        axes[0].plot([b["best"]], [b["rebound_pct"]], "k*", ms=12)
    axes[0].set_ylabel("rebound rate [%]")
    axes[1].set_ylabel("spray range [mm]")
    for ax in axes:
        ax.set_xlabel(spec["label"])
        ax.grid(alpha=0.3)
        ax.set_ylim(bottom=0)  # both are >= 0; a t interval of few seeds reaching below is cut here
    axes[0].set_ylim(top=min(100.0, axes[0].get_ylim()[1]))  # and a rebound rate is at most 100 %
    axes[0].legend(title="aggregate class (star: lowest mean)", fontsize=8)
    fixed = ", ".join(f"{k} = {v:g}" for k, v in summary["fixed"].items())
    fig.suptitle(
        f"{spec['table']} study ({fixed}; mean and 95 % CI over {summary['seeds']} seeds, dotted: each seed)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


__all__ = ["CLASSES", "STUDIES", "run_sweep"]
