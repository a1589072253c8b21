"""Replicates over seeds: one run per seed (a different random packing), mean and 95 %
confidence interval of every figure.

Runs go through the batch executor (``executor.py``: a local process pool, one Taichi
runtime per worker, one thread each).  Each finished run is written to
``DIR/runs/seed_<k>.json`` at once, and a restarted batch skips the seeds already there, so
killing a batch loses only the runs in flight.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..shotcrete.feed import deposit_loss
from ..shotcrete.settings import SprayConfig

FIGURES = (
    "rebound_pct",
    "spray_range_mm",
    "rebound_mortar_pct",
    "rebound_aggregate_pct",
    "mass_sprayed_kg",
    "mass_stuck_kg",
)


def ci95(values) -> tuple[float, float]:
    """Mean and half-width of the 95 % confidence interval (Student t; nan for one value)."""
    from scipy import stats

    v = np.asarray([x for x in values if x is not None and np.isfinite(x)], dtype=float)
    if len(v) == 0:
        return float("nan"), float("nan")
    if len(v) == 1:
        return float(v[0]), float("nan")
    h = stats.t.ppf(0.975, len(v) - 1) * v.std(ddof=1) / math.sqrt(len(v))
    return float(v.mean()), float(h)


def stamp_runs(runs_dir: Path, cfg: SprayConfig, arch: str, out_dir) -> None:
    """Create ``runs_dir`` and record the settings its runs belong to; refuse a folder that
    already holds runs of other settings (restarts must not mix them)."""
    runs_dir.mkdir(parents=True, exist_ok=True)
    stamp = runs_dir / "settings.json"
    wanted = json.loads(json.dumps(cfg.as_dict() | {"arch": arch}, default=float))
    if stamp.exists():
        stored = json.loads(stamp.read_text())
        if stored != wanted:
            # settings added to the code since (absent from the stamp) match when at their defaults
            defaults = json.loads(json.dumps(SprayConfig().as_dict(), default=float))
            differ = sorted(
                k
                for k in set(stored) | set(wanted)
                if stored.get(k, defaults.get(k)) != wanted.get(k, defaults.get(k))
            )
            if differ:
                from ..errors import SettingError

                shown = ", ".join(
                    f"{k}: stored {stored.get(k, defaults.get(k))!r}, now {wanted.get(k, defaults.get(k))!r}"
                    for k in differ[:4]
                )
                raise SettingError(
                    "--out",
                    str(out_dir),
                    "a folder whose stored runs have these settings "
                    f"(its runs differ in {shown}: choose another --out or delete it)",
                )
            stamp.write_text(json.dumps(wanted, indent=1))
    else:
        stamp.write_text(json.dumps(wanted, indent=1))


def run_seeds(
    cfg: SprayConfig,
    seeds: int,
    out_dir: str | Path,
    workers: int = 2,
    arch: str = "cpu",
    log=print,
    frames: bool = False,
    output: dict | None = None,
    trace: bool = False,
) -> list[dict]:
    """Run ``seeds`` replicates (seeds 1..N) through the batch executor, each stored as
    ``out_dir/runs/seed_<k>.json``; seeds already stored are not run again.  With ``frames``,
    seed 1 draws side/front views into ``out_dir/frames``; with ``trace``, every seed run
    writes its figures over time to ``out_dir/trace/seed_<k>.csv``."""
    from ..shotcrete.job import run_spray
    from .executor import Job, run_jobs

    runs_dir = Path(out_dir) / "runs"
    stamp_runs(runs_dir, cfg, arch, out_dir)
    fdir = str(Path(out_dir) / "frames") if frames else None
    jobs = [
        Job(
            cfg.as_dict(),
            k,
            arch,
            extra={"frames_dir": fdir if k == 1 else None, "output": _seed_output(output, k)}
            | ({"trace_csv": str(Path(out_dir) / "trace" / f"seed_{k}.csv")} if trace else {}),
        )
        for k in range(1, seeds + 1)
    ]
    return run_jobs(
        jobs, runs_dir, workers=workers, log=log, fn=run_spray, label="runs", name=lambda j: f"seed_{j.seed}"
    )


def _seed_output(output: dict | None, seed: int) -> dict | None:
    """One seed's output options (``output.run.options``: VTU and view for seed 1 only)."""
    if output is None:
        return None
    from ..output.run import for_seed

    return for_seed(output, seed)


#: the jet's exit figures a summary carries (``exit_<key>`` with its ci95 over seeds)
EXIT_FIGURES = ("speed_p10_m_s", "speed_p50_m_s", "speed_p90_m_s", "divergence_p50_deg", "divergence_p90_deg")


#: continuous spraying's figures a summary carries with their ci95 over seeds (``shotcrete.feed``)
CONTINUOUS_FIGURES = (
    "rebound_first_batch_pct",
    "rebound_later_half_pct",
    "layer_axis_mm",
    "height_axis_mm",
    "solid_fraction_axis",
    "fell_off_kg",
)


def summarize(runs: list[dict], cfg: SprayConfig) -> dict:
    out: dict = {"seeds": len(runs), "particles": int(np.mean([r["particles"] for r in runs]))}
    for key in FIGURES:
        m, h = ci95([r[key] for r in runs])
        out[key] = m
        out[f"{key}_ci95"] = h
    out["wall_time_s"] = float(sum(r["wall_time_s"] for r in runs))
    out["wall_time_per_run_s"] = float(np.mean([r["wall_time_s"] for r in runs]))
    out["in_nozzle_kg"] = float(np.mean([r["in_nozzle_kg"] for r in runs]))
    out["late_kg"] = float(np.mean([r.get("late_kg", 0.0) for r in runs]))
    out["aggregate_size_is"] = cfg.aggregate_size_is
    exits = [r.get("exit") for r in runs]
    if exits and all(e is not None for e in exits):  # the jet as it left the outlet (measure.exit_figures)
        for key in EXIT_FIGURES:
            out[f"exit_{key}"], out[f"exit_{key}_ci95"] = ci95([e[key] for e in exits])
    losses = [deposit_loss(r.get("continuous") or {}) for r in runs]  # {} for batch spraying
    conts = [(r.get("continuous") or {}) | loss for r, loss in zip(runs, losses)]
    for key in CONTINUOUS_FIGURES:  # runs stored before a figure existed lack it: then it is left out
        vals = [c.get(key) for c in conts]
        if vals and all(v is not None for v in vals):
            out[key], out[f"{key}_ci95"] = ci95(vals)
    out["rebound_curve"] = {  # continuous spraying: each seed's rebound and layer against the sprayed mass
        str(r["seed"]): r["continuous"]["rebound_curve"] for r in runs if r.get("continuous")
    } or None
    out["per_seed"] = [
        {
            k: r[k]
            for k in (
                "seed",
                "rebound_pct",
                "spray_range_mm",
                "particles",
                "steps",
                "simulated_s",
                "stop_reason",
                "wall_time_s",
            )
        }
        | loss
        for r, loss in zip(runs, losses)
    ]
    return out
