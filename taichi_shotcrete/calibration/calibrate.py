"""Calibration of the spraying model against measured field data.

Method (a design of experiments and a surrogate; the paper calibrated by hand):

1. **Parameters.**  A documented set of scene settings, each with bounds and a scale (log
   or linear); by default the two Table 6 multipliers the rebound is most sensitive to,
   ``bond_strength_scale`` (all parallel-bond strengths) and ``friction_scale`` (all
   friction coefficients); ``--param NAME=LO:HI[:log|lin]`` chooses others.
2. **Design.**  ``points`` settings from a scrambled Sobol sequence over the unit box of the
   parameters (``scipy.stats.qmc``), each run for every data group with the *same* seeds
   1..S (common random numbers: the packings do not change between trials, so differences
   between trials are the parameters' effect, not noise; and the field shapes, hence the
   compiled kernels, are shared by all trials of a group).  ``given_trials`` adds settings
   whose runs may already be stored (the residual loop's refit passes the previous design
   and fit with the new effect off): they join the design as points of their own, and the
   store skips the runs it holds.
3. **Surrogate.**  Per group and output (rebound %, range mm) a smoothing thin-plate RBF
   over the design (``scipy.interpolate.RBFInterpolator``, degree-1 tail), its smoothing
   chosen by leave-one-point-out cross-validation; its predictions are clipped to what a run
   can measure (rebound 0-100 %, range >= 0).
4. **Fit.**  Minimise on the surrogates the weighted sum of squares
   ``J = sum_g w_r ((R_g - R_g^meas) / 1 pp)^2 + w_s ((S_g - S_g^meas) / 10 mm)^2`` (weights
   ``w_r = w_s = 1`` by default: 1 pp of rebound counts as much as 10 mm of range) with
   ``scipy.optimize.differential_evolution`` inside the bounds.
5. **Check.**  Run the simulator at the fitted parameters for every group with
   ``check_seeds`` seeds: the in-sample table (mean, 95 % CI) is measured, not predicted.
6. **Leave one group out.**  For each group, refit on the other groups (surrogates) and
   predict the held-out group with its surrogate at those parameters; the held-out group's
   measured values are never used for its prediction.  The spread of these refits gives
   the parameters' jackknife standard error.

Every batch goes through :mod:`.executor` (local pool or Dask; finished runs are stored and
skipped on restart).
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ..batch.executor import Job, run_jobs, write_json
from ..batch.field import fitted_config, group_config
from ..batch.replicates import ci95
from ..errors import SettingError
from ..shotcrete.settings import SprayConfig
from .baselines import paper_mae, regression_mae
from .emulator import GPSurrogate, check_emulator, optimistic_point
from .fit_report import _write_fitted_toml, _write_outputs
from .surrogate import (
    DEFAULT_PARAMS,
    OUTPUT_BOUNDS,
    RANGE_SCALE_MM,
    REBOUND_SCALE_PP,
    Surrogate,
    design_points,
    fit_params,
    misfit_terms,
)


def calibrate(
    groups: list[dict],
    base: SprayConfig,
    out_dir,
    params=DEFAULT_PARAMS,
    points: int = 12,
    seeds: int = 1,
    check_seeds: int = 3,
    weights=(1.0, 1.0),
    workers: int = 2,
    dask=None,
    arch: str = "cpu",
    log=print,
    store=None,
    fn=None,
    keep_surrogates: bool = False,
    fit_only: bool = False,
    given_trials: list[dict] | None = None,
    refine: int = 0,
    extra_jobs=None,
    emulator: str = "rbf",
    _history: list[dict] | None = None,
) -> dict:
    """Run the calibration; writes ``out_dir``/report.json, report.md, fitted.toml,
    trials.csv and plots; returns the report.  ``fn(cfg, seed, arch) -> dict`` replaces
    the spraying run (tests use closed-form stand-ins).

    Before the check runs, ``out_dir``/fit.json and fitted.toml hold the fit from the design
    alone (leave-one-group-out figures, and the surrogates' in-sample prediction);
    ``fit_only`` stops there and returns that.  ``given_trials``: further design points, each a
    value for every parameter (inside its bounds), run after the ``points`` Sobol points and
    used exactly as given (so that runs stored under those settings are found).

    ``refine`` rounds of sequential design: after the check runs, the fit joins the design as
    a given trial (its check runs of seeds 1..``seeds`` are that trial's design runs, found in
    the store), the surrogates are rebuilt and the fit and check are done again; each round
    costs one check run per group and check seed.  The rounds stop early when a fit lands on
    a design point already run.  ``report["refine_history"]`` holds every round's fit and
    MAE figures; the files in ``out_dir`` are the last finished round's.

    ``extra_jobs(fitted) -> list[Job]``: runs that depend on the final fit only (the loop's
    next signatures), run in one batch with the last round's check runs so that no worker
    idles while the slowest check run finishes; their results go to the store only.

    ``emulator``: "rbf" (the thin-plate spline, default) or "gp", the Gaussian process that
    carries the seed noise (:mod:`.emulator`; its noise is the measured seed variance with two or
    more ``seeds``, a fitted level with one); with "gp" each refine round adds, beside the fit,
    the emulator's optimistic point (``emulator.optimistic_point``: uncertain and promising),
    whose design runs cost one run per group and seed more."""
    from ..shotcrete.job import run_spray

    fn = fn or run_spray
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    store = Path(store) if store else out_dir / "runs"
    if len(groups) < 2:
        raise SettingError(
            "--data", f"{len(groups)} group(s)", "at least 2 groups (leave-one-group-out needs them)"
        )
    params = list(params)
    check_emulator(emulator)
    if not (isinstance(refine, int) and refine >= 0):
        raise SettingError("--refine", refine, "an integer >= 0")
    if refine > 0 and check_seeds < seeds:
        raise SettingError(
            "--refine",
            refine,
            f"0 unless --check-seeds ({check_seeds}) >= --seeds ({seeds}): "
            "the check runs become the next round's design runs",
        )
    points_asked = points
    given = [dict(t) for t in (given_trials or [])]
    for t in given:
        for p in params:
            v = t.get(p.name)
            if v is None or not (p.lo <= v <= p.hi):
                raise SettingError(
                    "given_trials", f"{p.name} = {v}", f"a value in [{p.lo:g}, {p.hi:g}] for every parameter"
                )
    if points + len(given) < len(params) + 2:
        raise SettingError(
            "--points",
            points,
            f"at least {len(params) + 2 - len(given)} for {len(params)} parameter(s)"
            + (f" and {len(given)} given trial(s)" if given else ""),
        )
    t0 = time.perf_counter()
    d = len(params)
    U = design_points(params, points) if points > 0 else np.zeros((0, d))
    trial_settings = [{p.name: p.from_unit(u[i]) for i, p in enumerate(params)} for u in U]
    trial_settings += [{p.name: float(t[p.name]) for p in params} for t in given]
    U = np.vstack([U] + [np.array([[p.to_unit(t[p.name]) for p in params]]) for t in given])
    points = len(trial_settings)
    # 1. the design: every trial x group x seed (common random numbers: seeds 1..S)
    jobs = []
    for t, ts in enumerate(trial_settings):
        for g in groups:
            cfg = group_config(base, g).with_settings(ts)
            for s in range(1, seeds + 1):
                jobs.append(
                    Job(cfg.as_dict(), s, arch, tag={"phase": "design", "trial": t, "group": g["group"]})
                )
    log(
        f"calibrate: {d} parameter(s) {', '.join(p.name for p in params)}; {points} trials"
        + (f" ({len(given)} of them given)" if given else "")
        + f" x {len(groups)} groups "
        f"x {seeds} seed(s) = {len(jobs)} runs"
    )
    res = run_jobs(
        jobs, store, workers=workers, dask=dask, log=log, label="design runs", fn=fn, allow_failures=True
    )
    # trial history
    table: dict[tuple[int, int], list[dict]] = {}
    for j, r in zip(jobs, res):
        table.setdefault((j.tag["trial"], j.tag["group"]), []).append(r)
    with open(out_dir / "trials.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            ["trial"]
            + [p.name for p in params]
            + ["group", "seed", "rebound_pct", "spray_range_mm", "particles", "wall_time_s"]
        )
        for j, r in zip(jobs, res):
            t = j.tag["trial"]
            w.writerow(
                [t]
                + [f"{trial_settings[t][p.name]:.6g}" for p in params]
                + [
                    j.tag["group"],
                    j.seed,
                    f"{r['rebound_pct']:.4f}",
                    f"{r['spray_range_mm']:.2f}",
                    r["particles"],
                    f"{r['wall_time_s']:.1f}",
                ]
                + ([r["failed"]] if "failed" in r else [])
            )
    # 2. surrogates
    surr = {}
    for g in groups:
        for key in ("rebound_pct", "spray_range_mm"):
            y = [
                np.nanmean([r[key] for r in table[(t, g["group"])]])
                if any(np.isfinite(r[key]) for r in table[(t, g["group"])])
                else np.nan
                for t in range(points)
            ]
            if emulator == "gp":
                runs_t = [[r[key] for r in table[(t, g["group"])]] for t in range(points)]
                width = max(len(r) for r in runs_t)
                R = np.array([r + [np.nan] * (width - len(r)) for r in runs_t], dtype=float)
                surr[(g["group"], key)] = GPSurrogate(U, y, OUTPUT_BOUNDS[key], runs=R)
            else:
                surr[(g["group"], key)] = Surrogate(U, y, OUTPUT_BOUNDS[key])
    # 3. fit on all groups, and leave one group out
    all_idx = list(range(len(groups)))
    u_star, j_star = fit_params(surr, groups, all_idx, d, weights)
    fitted = {p.name: p.from_unit(u_star[i]) for i, p in enumerate(params)}
    loo = []
    for k in all_idx:
        u_k, _ = fit_params(surr, groups, [i for i in all_idx if i != k], d, weights)
        gid = groups[k]["group"]
        loo.append(
            {
                "group": gid,
                "params": {p.name: p.from_unit(u_k[i]) for i, p in enumerate(params)},
                "rebound_pct": float(surr[(gid, "rebound_pct")](u_k)[0]),
                "spray_range_mm": float(surr[(gid, "spray_range_mm")](u_k)[0]),
            }
        )
    n = len(groups)
    jack = {}
    for p in params:
        vals = np.array([p.to_unit(l["params"][p.name]) for l in loo])
        se_u = math.sqrt((n - 1) / n * ((vals - vals.mean()) ** 2).sum())
        # on the parameter's own scale: a factor for log parameters, +- for linear ones
        if p.log:
            jack[p.name] = {
                "value": fitted[p.name],
                "factor_1se": float(math.exp(se_u * (math.log(p.hi) - math.log(p.lo)))),
            }
        else:
            jack[p.name] = {"value": fitted[p.name], "se": float(se_u * (p.hi - p.lo))}
    # the fit as it stands before the check runs (a calibration stopped during them keeps it)
    fit = _fit_summary(
        groups,
        surr,
        u_star,
        j_star,
        fitted,
        jack,
        loo,
        params,
        points,
        seeds,
        len(jobs),
        time.perf_counter() - t0,
    )
    write_json(out_dir / "fit.json", fit, indent=1)
    _write_fitted_toml(out_dir, fitted)
    log(
        f"calibrate: fit written to {out_dir / 'fit.json'} (leave-one-group-out MAE rebound "
        f"{fit['loo_mae_rebound_pp']:.2f} pp, range {fit['loo_mae_range_mm']:.1f} mm)"
    )
    if fit_only:
        return fit
    # 4. check runs at the fitted parameters
    cjobs = []
    for g in groups:
        cfg = fitted_config(base, g, fitted)
        for s in range(1, check_seeds + 1):
            cjobs.append(Job(cfg.as_dict(), s, arch, tag={"phase": "check", "group": g["group"]}))
    extra = list(extra_jobs(fitted)) if (extra_jobs is not None and refine == 0) else []
    log(
        f"calibrate: fitted {', '.join(f'{k} = {v:.4g}' for k, v in fitted.items())}; "
        f"checking with {check_seeds} seed(s) per group"
        + (f", beside {len(extra)} run(s) of the next step" if extra else "")
    )
    cres = run_jobs(
        cjobs + extra,
        store,
        workers=workers,
        dask=dask,
        log=log,
        label="check runs" + (" and the next step's runs" if extra else ""),
        fn=fn,
        allow_failures=True,
    )[: len(cjobs)]
    by_group: dict[int, list[dict]] = {}
    for j, r in zip(cjobs, cres):
        by_group.setdefault(j.tag["group"], []).append(r)
    paper = paper_mae(groups)
    rows = []
    head = (
        "group",
        "aggregate_mm",
        "spray_distance_m",
        "contraction_angle_deg",
        "measured_rebound_pct",
        "measured_spray_range_mm",
    )
    for g, f in zip(groups, fit["groups"]):
        runs = by_group[g["group"]]
        rb, rb_h = ci95([r["rebound_pct"] for r in runs])
        sr, sr_h = ci95([r["spray_range_mm"] for r in runs])
        # the fit's row (the group, its surrogate and leave-one-group-out values) with the check runs
        row = (
            {k: f[k] for k in head}
            | {
                "rebound_pct": rb,
                "rebound_pct_ci95": rb_h,
                "spray_range_mm": sr,
                "spray_range_mm_ci95": sr_h,
                "error_rebound_pp": rb - g["rebound_pct"],
                "error_range_mm": sr - g["spray_range_mm"],
                "error_rebound_beyond_ci": bool(np.isfinite(rb_h) and abs(rb - g["rebound_pct"]) > rb_h),
                "error_range_beyond_ci": bool(np.isfinite(sr_h) and abs(sr - g["spray_range_mm"]) > sr_h),
            }
            | {k: v for k, v in f.items() if k not in head and k != "loo_params"}
        )
        if paper:
            pg = paper["per_group"][g["group"]]
            row["paper_rebound_pct"], row["paper_spray_range_mm"] = pg["rebound_pct"], pg["spray_range_mm"]
        rows.append(row)
    mae = lambda k: float(np.mean([abs(r[k]) for r in rows]))
    report = {
        "in_sample_mae_rebound_pp": mae("error_rebound_pp"),
        "in_sample_mae_range_mm": mae("error_range_mm"),
        "loo_mae_rebound_pp": mae("loo_error_rebound_pp"),
        "loo_mae_range_mm": mae("loo_error_range_mm"),
        "fitted": fitted,
        "fitted_uncertainty": jack,
        "parameters": [asdict(p) for p in params],
        "weights": {
            "rebound": weights[0],
            "range": weights[1],
            "rebound_scale_pp": REBOUND_SCALE_PP,
            "range_scale_mm": RANGE_SCALE_MM,
        },
        "objective_at_fit": j_star,
        "design": {
            "points": points,
            "seeds": seeds,
            "check_seeds": check_seeds,
            "sampler": "scrambled Sobol (seed 0)",
            "given_trials": len(given),
            "trial_settings": trial_settings,
            "surrogate": "thin-plate RBF, smoothing by leave-one-point-out CV"
            if emulator == "rbf"
            else "Gaussian process (Matern 5/2, anisotropic; noise: "
            + next(iter(surr.values())).noise_source
            + ")",
            "emulator": emulator,
            "surrogate_cv_rmse": {f"{k[0]}:{k[1]}": s.cv_rmse for k, s in surr.items()},
        },
        "loo_source": "surrogate of the held-out group at the parameters refitted without it",
        "loo_params": {str(f["group"]): f["loo_params"] for f in fit["groups"]},
        "paper": None
        if paper is None
        else {k: paper[k] for k in ("in_sample_rebound_pp", "in_sample_range_mm")},
        "regression": regression_mae(groups),
        "groups": rows,
        "runs": len(jobs) + len(cjobs),
        "wall_time_s": time.perf_counter() - t0,
        "preset_settings": {k: v for k, v in base.as_dict().items()},
    }
    # the objective the fit minimises, measured by the check runs instead of the surrogates
    report["check_objective"] = float(
        sum(sum(misfit_terms(r["error_rebound_pp"], r["error_range_mm"], weights)) for r in rows)
    )
    history = list(_history or []) + [
        {
            "round": len(_history or []),
            "trials": points,
            "fitted": fitted,
            "check_objective": report["check_objective"],
            **{
                k: report[k]
                for k in (
                    "in_sample_mae_rebound_pp",
                    "in_sample_mae_range_mm",
                    "loo_mae_rebound_pp",
                    "loo_mae_range_mm",
                    "objective_at_fit",
                )
            },
        }
    ]
    report["refine_history"] = history
    _write_outputs(report, out_dir, surr, U, params, groups)
    if refine > 0:
        nearest = float(np.min(np.linalg.norm(U - u_star[None, :], axis=1)))
        if nearest < 1e-3:
            log(
                f"calibrate: the fit is a design point already run (unit distance {nearest:.1e}); no "
                "further round"
            )
        else:
            log(f"calibrate: refine round {len(history)}: the fit joins the design as trial {points}")
            more = [fitted]
            if emulator == "gp":  # and where the emulator is uncertain and promising (emulator.py)
                u_opt, j_opt = optimistic_point(surr, groups, d, weights)
                far = min(
                    float(np.min(np.linalg.norm(U - u_opt[None, :], axis=1))),
                    float(np.linalg.norm(u_opt - u_star)),
                )
                if far >= 1e-3:
                    more.append({p.name: p.from_unit(u_opt[i]) for i, p in enumerate(params)})
                    history[-1]["explored"] = more[-1] | {"optimistic_misfit": j_opt}
                    log(
                        f"calibrate: ... and the emulator's optimistic point as trial {points + 1}: "
                        + ", ".join(f"{k} = {v:.4g}" for k, v in more[-1].items())
                    )
            return calibrate(
                groups,
                base,
                out_dir,
                params=params,
                points=points_asked,
                seeds=seeds,
                check_seeds=check_seeds,
                weights=weights,
                workers=workers,
                dask=dask,
                arch=arch,
                log=log,
                store=store,
                fn=fn,
                keep_surrogates=keep_surrogates,
                given_trials=given + more,
                refine=refine - 1,
                extra_jobs=extra_jobs,
                emulator=emulator,
                _history=history,
            )
    if keep_surrogates:  # for the residual analysis (loop.py); not written to report.json
        report["_surrogates"] = surr
        report["_u_star"] = u_star.tolist()
    return report


def _fit_summary(
    groups, surr, u_star, j_star, fitted, jack, loo, params, points, seeds, runs, wall_s
) -> dict:
    """The fit from the design runs alone: fitted values, leave-one-group-out predictions and
    the surrogates' prediction at the fit (no check runs: not a measured in-sample figure)."""
    rows = []
    for g, l in zip(groups, loo):
        rb = float(surr[(g["group"], "rebound_pct")](u_star)[0])
        sr = float(surr[(g["group"], "spray_range_mm")](u_star)[0])
        rows.append(
            {
                "group": g["group"],
                "aggregate_mm": g["aggregate_mm"],
                "spray_distance_m": g["spray_distance_m"],
                "contraction_angle_deg": g["contraction_angle_deg"],
                "measured_rebound_pct": g["rebound_pct"],
                "measured_spray_range_mm": g["spray_range_mm"],
                "surrogate_rebound_pct": rb,
                "surrogate_spray_range_mm": sr,
                "loo_rebound_pct": l["rebound_pct"],
                "loo_spray_range_mm": l["spray_range_mm"],
                "loo_error_rebound_pp": l["rebound_pct"] - g["rebound_pct"],
                "loo_error_range_mm": l["spray_range_mm"] - g["spray_range_mm"],
                "loo_params": l["params"],
            }
        )
    mae = lambda f: float(np.mean([abs(f(r)) for r in rows]))
    paper = paper_mae(groups)
    return {
        "fitted": fitted,
        "fitted_uncertainty": jack,
        "objective_at_fit": j_star,
        "loo_mae_rebound_pp": mae(lambda r: r["loo_error_rebound_pp"]),
        "loo_mae_range_mm": mae(lambda r: r["loo_error_range_mm"]),
        "surrogate_in_sample_mae_rebound_pp": mae(
            lambda r: r["surrogate_rebound_pct"] - r["measured_rebound_pct"]
        ),
        "surrogate_in_sample_mae_range_mm": mae(
            lambda r: r["surrogate_spray_range_mm"] - r["measured_spray_range_mm"]
        ),
        "parameters": [asdict(p) for p in params],
        "design": {
            "points": points,
            "seeds": seeds,
            "surrogate_cv_rmse": {f"{k[0]}:{k[1]}": s.cv_rmse for k, s in surr.items()},
        },
        "paper": None
        if paper is None
        else {k: paper[k] for k in ("in_sample_rebound_pp", "in_sample_range_mm")},
        "regression": regression_mae(groups),
        "groups": rows,
        "runs": runs,
        "wall_time_s": wall_s,
    }


__all__ = ["calibrate"]
