"""The loop's before and after, measured by the simulator (issue 28, item 3;
``../shared/LOOP-AUDIT.md``: "the before/after figures can reward an inert effect").

A calibration's leave-one-group-out error is the *surrogate's* prediction of the held-out group
at the parameters refitted without it.  A surrogate fitted over more parameters can predict a
held-out group better by chance, and the audit measured a do-nothing effect that lowered the
surrogate's LOO range error while the simulator's error at the same parameters rose from 0.56
to 3.82 pp.  Here each held-out group g is **run**: the simulator at g's own fold parameters
(the fit without g, ``loo_params`` in the calibration's report), with the check seeds
1..C, and its error is the mean of those runs minus the measured value.  Both models, the base
fit and the fit with the added effects, are measured so, with the same seeds.

Per group the score is |error| / sigma summed over the two outputs (sigma: the comparison's
noise per group, :mod:`.noise`); the gain is the base score minus the refit's, averaged over the
groups, with its standard error from the per-group differences.  An effect is kept only when
that gain is above zero: a refit that does not improve the simulator-measured out-of-sample
error is dropped, and the report says so.  The runs are ordinary stored runs (their keys are
the fold's settings and the seed), so a second loop finds them.
"""

from __future__ import annotations

import math

import numpy as np

from ..batch.executor import Job, run_jobs
from ..batch.field import fitted_config
from .residual import OUTPUTS


def fold_jobs(groups: list[dict], base, rep: dict, seeds: int, arch: str, model: str) -> list[Job]:
    """The runs of every held-out group at its own fold's parameters, seeds 1..``seeds``."""
    folds = rep["loo_params"]
    return [
        Job(
            fitted_config(base, g, folds[str(g["group"])]).as_dict(),
            s,
            arch,
            tag={"phase": "confirm", "model": model, "group": g["group"]},
        )
        for g in groups
        for s in range(1, seeds + 1)
    ]


def _errors(groups: list[dict], jobs: list[Job], results: list[dict]) -> np.ndarray:
    """(groups, 2): the mean of each group's runs minus its measured value."""
    by: dict = {}
    for j, r in zip(jobs, results):
        by.setdefault(j.tag["group"], []).append([r.get(k, math.nan) for k, _, _ in OUTPUTS])
    mean = [np.nanmean(np.asarray(by[g["group"]], float), axis=0) for g in groups]
    return np.array([m - [g[k] for k, _, _ in OUTPUTS] for m, g in zip(mean, groups)])


def confirm_by_simulator(
    groups: list[dict],
    base,
    before: dict,
    after: dict,
    sigma,
    seeds: int,
    arch: str,
    store,
    workers: int = 2,
    dask=None,
    log=print,
    fn=None,
) -> dict:
    """Run both models' folds (module docstring) and compare; ``before``, ``after``: the
    calibration reports of the base fit and of the refit (each with ``loo_params``); ``sigma``:
    (groups, 2) noise sd per group, rebound pp and range mm."""
    jb = fold_jobs(groups, base, before, seeds, arch, "before")
    ja = fold_jobs(groups, base, after, seeds, arch, "after")
    kw = {"fn": fn} if fn is not None else {}
    res = run_jobs(
        jb + ja, store, workers=workers, dask=dask, log=log, label="simulator checks of the folds", **kw
    )
    eb, ea = _errors(groups, jb, res[: len(jb)]), _errors(groups, ja, res[len(jb) :])
    sig = np.asarray(sigma, dtype=float)
    sb, sa = (np.abs(eb) / sig).sum(axis=1), (np.abs(ea) / sig).sum(axis=1)
    d = sb - sa
    n = len(groups)
    gain = float(d.mean())
    se = float(d.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan
    mae = lambda e: {nm: float(np.abs(e[:, oi]).mean()) for oi, (_, nm, _) in enumerate(OUTPUTS)}
    return {
        "before": {"loo_mae": mae(eb), "score": float(sb.mean()), "errors": eb.tolist()},
        "after": {"loo_mae": mae(ea), "score": float(sa.mean()), "errors": ea.tolist()},
        "gain": gain,
        "gain_se": se,
        "improved": bool(np.isfinite(gain) and gain > 0.0),
        "runs": len(jb) + len(ja),
        "seeds": seeds,
        "method": (
            "each held-out group run at its own fold's parameters (the fit without it), seeds 1..C; score = "
            "sum over outputs of |mean of the runs - measured| / sigma, averaged over groups; kept if the "
            "refit's score is lower"
        ),
    }


def confirm_selection(
    groups, base, base_rep, rep, nested_scores, history, forced, check_seeds, arch, store, **kw
):
    """The loop's confirmation of its added effects (``run_loop``): the base fit against the last
    refit, each group at the noise of the last comparison (the structure test's pooled sigma when
    that is not usable); ``dropped`` when the refit did not improve and no effect was forced
    (an effect asked for with ``--add`` is kept, and the report says that it did not help)."""
    nz = nested_scores[-1].get("noise") if nested_scores else None
    if nz is not None and nz.get("usable"):
        sigma = nz["sigma"]
    else:
        sigma = [[history[0]["structure"][k]["sigma"] for _, k, _ in OUTPUTS] for _ in groups]
    c = confirm_by_simulator(groups, base, base_rep, rep, sigma, max(1, check_seeds), arch, store, **kw)
    c["dropped"] = bool(not c["improved"] and not forced)
    c["kept_as_forced"] = bool(not c["improved"] and forced)
    return c


def confirmation_line(c: dict) -> str:
    """report.md line."""
    b, a = c["before"]["loo_mae"], c["after"]["loo_mae"]
    outcome = "kept" if c["improved"] else "dropped"
    if c.get("kept_as_forced"):
        outcome = "not improved: kept as asked (--add)"
    return (
        f"Simulator-measured leave-one-group-out error ({c['runs']} runs, {c['seeds']} seed(s) a fold): "
        f"before {b['rebound_pp']:.2f} pp / {b['range_mm']:.1f} mm (score {c['before']['score']:.3f} sigma), "
        f"after {a['rebound_pp']:.2f} pp / {a['range_mm']:.1f} mm (score {c['after']['score']:.3f}); gain "
        f"{c['gain']:.3f} +- {c['gain_se']:.3f} sigma: {outcome}"
    )


__all__ = ["confirm_by_simulator", "confirm_selection", "confirmation_line", "fold_jobs"]
