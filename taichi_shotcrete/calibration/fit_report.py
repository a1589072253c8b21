"""What a calibration writes: ``fitted.toml`` (the fit as ``--params`` reads it back),
``report.json``, ``report.md``, ``trials.csv`` and ``calibration.png``."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from ..batch.executor import write_json
from ..errors import SettingError


def _write_fitted_toml(out_dir: Path, fitted: dict) -> None:
    lines = ["# Calibrated scene settings (shotcrete calibrate); use with --params FILE", "[settings]"] + [
        f"{k} = {_toml_value(v)}" for k, v in fitted.items()
    ]
    (out_dir / "fitted.toml").write_text("\n".join(lines) + "\n")


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v)) if isinstance(v, float) else str(v)
    return json.dumps(v)


def _write_outputs(report: dict, out_dir: Path, surr, U, params, groups) -> None:
    """The report's files (fitted.toml was written with fit.json, before the check runs)."""
    write_json(out_dir / "report.json", report, indent=1)
    with open(out_dir / "calibrated.csv", "w", newline="") as f:
        keys = [k for k in report["groups"][0]]
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in report["groups"]:
            w.writerow({k: (f"{v:.4g}" if isinstance(v, float) else v) for k, v in r.items()})
    (out_dir / "report.md").write_text(report_markdown(report))
    plot_report(report, out_dir / "calibration.png")


def report_markdown(rep: dict) -> str:
    fmt = lambda x: "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.2f}"
    L = [
        "# Calibration report",
        "",
        "Fitted: " + ", ".join(f"`{k}` = {v:.4g}" for k, v in rep["fitted"].items()),
        "",
        "| figure | rebound MAE [pp] | range MAE [mm] |",
        "|---|---|---|",
        f"| this model, in sample (check runs) | {fmt(rep['in_sample_mae_rebound_pp'])} | "
        f"{fmt(rep['in_sample_mae_range_mm'])} |",
        f"| this model, leave one group out | {fmt(rep['loo_mae_rebound_pp'])} | "
        f"{fmt(rep['loo_mae_range_mm'])} |",
    ]
    if rep.get("paper"):
        L.append(
            f"| paper's PFC3D, in sample | {fmt(rep['paper']['in_sample_rebound_pp'])} | "
            f"{fmt(rep['paper']['in_sample_range_mm'])} |"
        )
    rg = rep["regression"]
    L += [
        f"| linear regression (4 parameters), in sample | {fmt(rg['in_sample_rebound_pp'])} | "
        f"{fmt(rg['in_sample_range_mm'])} |",
        f"| linear regression, leave one group out | {fmt(rg['loo_rebound_pp'])} | "
        f"{fmt(rg['loo_range_mm'])} |",
        "",
        "| group | agg mm | dist m | angle | measured rebound | ours | LOO | measured range | ours | LOO |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rep["groups"]:
        L.append(
            f"| {r['group']} | {r['aggregate_mm']:g} | {r['spray_distance_m']:g} | "
            f"{r['contraction_angle_deg']:g} | "
            f"{r['measured_rebound_pct']:.2f} | {r['rebound_pct']:.2f} ± {fmt(r['rebound_pct_ci95'])} | "
            f"{r['loo_rebound_pct']:.2f} | {r['measured_spray_range_mm']:.0f} | {r['spray_range_mm']:.0f} ± "
            f"{fmt(r['spray_range_mm_ci95'])} | {r['loo_spray_range_mm']:.0f} |"
        )
    L += ["", f"{rep['runs']} runs, {rep['wall_time_s']:.0f} s. LOO predictions: {rep['loo_source']}.", ""]
    return "\n".join(L)


def plot_report(rep: dict, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = rep["groups"]
    g = np.arange(len(rows))
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for ax, key, meas, unit in (
        (axes[0], "rebound_pct", "measured_rebound_pct", "rebound rate [%]"),
        (axes[1], "spray_range_mm", "measured_spray_range_mm", "spray range [mm]"),
    ):
        w = 0.2
        ax.bar(g - 1.5 * w, [r[meas] for r in rows], w, label="measured (field)")
        if "paper_" + key in rows[0]:
            ax.bar(g - 0.5 * w, [r["paper_" + key] for r in rows], w, label="paper's PFC3D")
        ax.bar(
            g + 0.5 * w,
            [r[key] for r in rows],
            w,
            yerr=[r[key + "_ci95"] if np.isfinite(r[key + "_ci95"]) else 0 for r in rows],
            capsize=2,
            label="this model, calibrated (95 % CI)",
        )
        ax.bar(g + 1.5 * w, [r["loo_" + key] for r in rows], w, label="this model, group left out")
        ax.set_xticks(g, [str(r["group"]) for r in rows])
        ax.set_xlabel("group")
        ax.set_ylabel(unit)
        ax.grid(alpha=0.3, axis="y")
    axes[0].legend(fontsize=8)
    fig.suptitle(
        f"Calibration: in-sample MAE {rep['in_sample_mae_rebound_pp']:.2f} pp / "
        f"{rep['in_sample_mae_range_mm']:.1f} mm;"
        f" leave-one-group-out {rep['loo_mae_rebound_pp']:.2f} pp / {rep['loo_mae_range_mm']:.1f} mm",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def read_params_file(path) -> dict:
    """Settings from a ``fitted.toml`` ([settings] table) for --params."""
    import tomllib

    p = Path(path)
    if not p.exists():
        raise SettingError("--params", str(p), "an existing TOML file (e.g. a calibration's fitted.toml)")
    with open(p, "rb") as f:
        data = tomllib.load(f)
    if "settings" not in data or not isinstance(data["settings"], dict):
        raise SettingError("--params", str(p), "a TOML file with a [settings] table")
    return dict(data["settings"])
