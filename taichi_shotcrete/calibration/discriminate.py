"""Runs placed where the competing models differ (issue 28, item 4): ``shotcrete loop
--discriminate N`` makes the N runs that :mod:`.design` plans, and compares again.

The design adds seeds, one at a time, to the groups where one more check run raises most the
noncentrality of the null model against its nearest rival.  Here those runs are made at the
base fit (seeds after the check and reference seeds, C + n_sig + 1, ..., so no run is both a
check run and a signature's reference), each group's check value becomes the mean of its C_g
runs, its sigma sqrt(s^2 / C_g + m^2) (s: its class's robust seed sd over every run at the fit,
the new ones included; m: the measurement sd), and the nested comparison is made again on these.
The comparison after the runs decides the step's verdict; the one before is kept beside it with
what each run was expected to buy (the design's noncentrality gain) and what the runs bought
(the noncentrality of null against rival, the nested gain and its standard error, before and
after).  The structure test and the errors reported stay on the calibration's own check runs."""

from __future__ import annotations

import numpy as np

from ..batch.executor import Job, run_jobs
from ..batch.field import fitted_config
from .compare import loop_comparison, null_argument
from .design import model_difference
from .noise import class_noise, runs_at_fit
from .residual import OUTPUTS


def _summary(cmp: dict) -> dict:
    n = cmp["nested"]
    return {
        "choice": cmp["choice"],
        "accepted": cmp["accepted"],
        "nested_gain": n["gain"],
        "nested_gain_se": n["gain_se"],
        "selection_score": n["selection_score"],
        "null_score": n["null_score"],
        "familywise_p": dict(cmp["familywise"]["adjusted_p"]),
    }


def discriminate(
    groups: list[dict],
    base,
    fitted: dict,
    nested: dict,
    J,
    signatures: dict,
    bounds: dict,
    n_sig: int,
    measurement_sd,
    permutations: int,
    alpha: float,
    *,
    check_seeds: int,
    arch: str,
    store,
    workers: int = 2,
    dask=None,
    log=print,
    fn=None,
    **_ignored,
) -> dict:
    """The module docstring for one step: ``nested`` is the step's comparison with its ``design``
    (``design.discriminating_design``); the keywords are the loop's ``common`` (others ignored).
    Returns the comparison after the runs, with ``discriminating_runs`` (the runs, seeds per
    group, before and after) and ``noise``."""
    d = nested["design"]
    C = np.asarray(d["seeds"], dtype=int)
    jobs = []
    for g, cg in zip(groups, C):
        cfg = fitted_config(base, g, fitted).as_dict()
        first = check_seeds + n_sig + 1
        for sd in range(first, first + int(cg) - check_seeds):
            jobs.append(Job(cfg, sd, arch, tag={"phase": "discriminate", "group": g["group"]}))
    res = run_jobs(jobs, store, workers=workers, dask=dask, log=log, label="discriminating runs", fn=fn)
    extra: dict = {}
    for j, r in zip(jobs, res):
        extra.setdefault(j.tag["group"], []).append([r[k] for k, _, _ in OUTPUTS])
    checks = runs_at_fit(groups, base, fitted, check_seeds, arch, store)
    every = runs_at_fit(groups, base, fitted, check_seeds + n_sig, arch, store)
    rows, runs = [], {}
    for g in groups:
        add = np.asarray(extra.get(g["group"], []), dtype=float).reshape(-1, 2)
        own = np.vstack([checks[g["group"]], add])
        runs[g["group"]] = np.vstack([every[g["group"]], add])
        rows.append({k: float(v) for (k, _, _), v in zip(OUTPUTS, own.mean(axis=0))} | {"runs": len(own)})
    n_runs = {g["group"]: r["runs"] for g, r in zip(groups, rows)}
    noise = class_noise(groups, runs, n_runs, measurement_sd)  # each group's sigma over its own runs
    sigma = np.asarray(noise["sigma"], dtype=float)
    noise["usable"] = bool(np.all(np.isfinite(sigma)) and sigma.min() > 0)
    noise["source"] = "per aggregate class, every run at the fit, each group's sigma over its own runs"
    null_key = null_argument(nested["null_model"])
    after = loop_comparison(
        groups, rows, J, signatures, bounds, sigma, null_key, permutations, alpha, noise["source"]
    )
    diff = model_difference(groups, rows, J, signatures, bounds, sigma, null_key, d["rival"])
    lam_after = float(((diff / sigma) ** 2).sum())
    before = _summary(nested)
    per = ", ".join(f"group {g}: {len(v)}" for g, v in extra.items())
    log(
        f"loop: {len(jobs)} discriminating runs ({per}); "
        f"nested gain {before['nested_gain']:+.3f} +- {before['nested_gain_se']:.3f} -> "
        f"{after['nested']['gain']:+.3f} +- {after['nested']['gain_se']:.3f}, accepted "
        f"{before['accepted'] or 'none'} -> {after['accepted'] or 'none'}"
    )
    after["discriminating_runs"] = {
        "runs": len(jobs),
        "planned": d["runs"],
        "seeds_per_group": {str(gid): int(c) for gid, c in n_runs.items()},
        "first_seed": check_seeds + n_sig + 1,
        "rival": d["rival"],
        "lambda_before": d["lambda_now"],
        "lambda_expected": d["lambda_after"],
        "lambda_measured": lam_after,
        "before": before,
        "after": _summary(after),
        "check_values": rows,
    }
    after["noise"] = noise
    return after


def discriminate_lines(dr: dict) -> list[str]:
    """report.md lines: what the discriminating runs bought."""
    b, a = dr["before"], dr["after"]
    return [
        "",
        f"Discriminating runs: {dr['runs']} (seeds from {dr['first_seed']}; runs per group: "
        + ", ".join(f"{g}: {c}" for g, c in dr["seeds_per_group"].items())
        + f"). Noncentrality of the null against {dr['rival']}: {dr['lambda_before']:.2f} before, "
        f"{dr['lambda_expected']:.2f} expected, {dr['lambda_measured']:.2f} measured after.",
        "",
        "| | nested gain [σ] | its se | choice | accepted |",
        "|---|---|---|---|---|",
    ] + [
        f"| {lab} | {x['nested_gain']:+.3f} | {x['nested_gain_se']:.3f} | {x['choice'] or 'none'} | "
        f"{x['accepted'] or 'none'} |"
        for lab, x in (("before the runs", b), ("after the runs", a))
    ]


__all__ = ["discriminate", "discriminate_lines"]
