"""Close the loop with measured data: residual, trace it to a missing effect, add it.

``shotcrete loop --data CSV --out DIR`` does, in order:

1. **Base calibration** of the paper's physics (:func:`.calibrate.calibrate`, default
   parameters) and the residual per group and output, r = measured - model (model: the
   check runs' mean at the fitted parameters, with its 95 % CI over seeds).
2. **Structure.**  Per output, the residuals regressed on the design factors (aggregate
   size, distance, angle) with an F test, and the residuals against the seed spread
   (chi-square of r / standard error of the model mean).  The model's seed spread is the
   only noise known; the measurement's own scatter is not in the data.  Each group's sigma is
   its aggregate class's robust seed sd over every stored run at the fit (:mod:`.noise`) with
   the measurement sd, where two runs of a group are stored; else one pooled figure.
3. **Signatures.**  For each candidate effect (:data:`.candidates.CANDIDATES`)
   and each of its settings, every group is run at the base fit with that setting at the
   end of its plausible range farthest from "off", and without it, with the same seeds
   (common random numbers: the same packings), so signature = with - without, per group.
   A setting whose "off" lies inside its range (the cushion's ratios, the angle's speed
   coefficient) is run at both ends and its signature is the change from the low end to
   the high end: an effect that acts on one side of "off" only (at the default preset a
   stronger wall bond changes nothing, a weaker one does) is seen whichever side it is.
   These seeds follow the check runs' (check_seeds + 1, ...): a signature paired with the
   very runs the residual is measured from would share their seed noise with the residual
   and fit it (measured with the real simulator: pure-noise synthetic data were traced to
   a candidate in 4 of 4 trials, permutation p 0.002).
4. **Ranking.**  Linearised around the base fit, a candidate explains the residual as
   ``r ~ J dp + sum_s a_s * signature_s`` (J: the base parameters' sensitivities from the
   calibration surrogates, so a candidate is not credited with what re-tuning the base
   parameters does).  Rebound and range are stacked, each in units of its noise sd sigma
   (the structure test's; with the calibration's 1 pp and 10 mm where sigma is not
   measured: at the default preset a range scatters by 98 mm, and in the calibration's
   units its noise would outweigh the rebound's 1.8 pp five to one).  Each candidate's
   score is the leave-one-group-out MAE of this fit (a setting whose "off" is an end of its
   range keeps a_s >= 0); its gain is the base model's LOO error (J dp only) minus its own,
   less ``penalty`` x (base error) per extra parameter; its p value is the share of 400
   permutations of its signatures over the groups that gain at least as much.  Reported, not
   deciding since issue 28: the **nested comparison** (:mod:`.compare`, ``report.json``
   "nested_scores") decides: base, a generic discrepancy (offset, offset + linear) and each
   candidate with it, leave-one-group-out in sigma units with the choice of effect refitted
   without the held-out group, against the offset-only model and a Freedman-Lane max-T test.
5. **Add the accepted** candidate (``verdict_method`` "nested"; with "ranking" the best whose
   penalised gain is > 0 and p < ``alpha``): recalibrate
   with the base parameters and the candidate's settings (their plausible ranges as
   bounds; the design takes over the last calibration's design points and fit with the
   effect off, whose runs are stored, and adds ``refit_points`` new Sobol points), report
   the error before and after (in sample and LOO, both outputs), whether each added
   effect's out-of-sample gain exceeds its standard error (:mod:`.gain`), and the fitted
   effect parameters with jackknife uncertainty.  Repeat while a candidate still helps (``max_effects``).

Verdict: ``"explained"`` when the final residual has no structure left (F test and
chi-square not significant) — including when the base model had none to begin with —
``"partly explained"`` when an effect was added but structure remains, ``"unexplained"``
when the residual has structure and no candidate explains it.
"""

from __future__ import annotations

import functools
import json
import time
from pathlib import Path

import numpy as np

from ..batch.executor import current_ledger, ledger_cost, record_runs
from ..errors import SettingError
from ..shotcrete.settings import SprayConfig
from .calibrate import calibrate
from .candidates import check_added
from .compare import METHOD, amplitude_bounds, loop_comparison, with_null
from .confirm import confirm_selection, confirmation_line
from .design import discriminating_design
from .discriminate import discriminate
from .gain import BASIS, gain_exceeds, out_of_sample_gain, seed_spread
from .noise import fit_noise
from .power import loop_power
from .ranking import (
    _bounds,
    _one_sided,
    candidate_signatures,
    rank_candidates,
    signature_entries,
    signature_jobs,
)
from .refit import refit_given_trials, refit_points
from .report import _markdown, _plots
from .residual import (
    MEASUREMENT_SD,
    OUTPUTS,
    _errors,
    replicate_seed_se,
    structure,
    surrogate_jacobian,
)
from .surrogate import DEFAULT_PARAMS, Param

VERDICT_METHODS = ("nested", "ranking")
REFERENCE_SEEDS_MIN = 2  # the default's floor of signature (and reference) seeds


def _counting_runs(f):
    """Run ``f`` inside its own run ledger (``executor.record_runs``), which the report reads."""

    @functools.wraps(f)
    def counted(*args, **kwargs):
        with record_runs():
            return f(*args, **kwargs)

    return counted


@_counting_runs
def run_loop(
    groups: list[dict],
    base: SprayConfig,
    out_dir,
    params=DEFAULT_PARAMS,
    candidates=None,
    points: int = 8,
    seeds: int = 1,
    check_seeds: int = 3,
    max_effects: int = 2,
    penalty: float = 0.1,
    alpha: float = 0.05,
    workers: int = 2,
    dask=None,
    arch: str = "cpu",
    log=print,
    store=None,
    fn=None,
    measurement_sd=MEASUREMENT_SD,
    signature_seeds: int | None = None,
    recalibrate: bool = True,
    prefetch: bool = True,
    add: list[str] | None = None,
    power_trials: int = 0,
    verdict_method: str = "nested",
    null: str = "offset",
    permutations: int = 999,
    confirm: bool = True,
    refit_refine: int = 2,
    discriminating_runs: int = 0,
    measurement_sd_estimate: dict | None = None,
    emulator: str = "rbf",
) -> dict:
    """The loop of the module docstring; writes ``out_dir``/report.json, report.md and plots.

    ``prefetch``: each calibration's check runs share one batch with the runs of the next
    signature step (they depend on the fit only), so that no worker waits for the slowest
    check run; they are wasted when the check finds nothing beyond noise.

    ``add``: candidate names to add in this order (a user's hypothesis), each recalibrated as a
    selected one is, whatever the structure test and the ranking say (both are still run and
    reported, and ``report.json`` lists them under ``forced``); after them the loop goes on as
    usual while ``max_effects`` allows.

    ``signature_seeds``: seeds of each signature's runs and of their reference runs at the fit
    (after the check seeds); default the check seeds, at least 2 (one would be a single reference
    run per group shared by every signature; asked for, it runs with a warning).

    ``power_trials``: with N > 0, after the first ranking, how strong each candidate's effect
    must be for the loop to find it, from N synthetic residuals per case built on the measured
    signatures and seed spread (:mod:`.power`; no new runs): ``out_dir``/power.md, power.csv,
    power_exact.png, power_noisy.png and ``report.json`` "power".

    ``verdict_method``: "nested" (default) adds the effect that :func:`.compare.compare_models`
    accepts (nested leave-one-group-out against the ``null`` discrepancy and every generic one,
    Freedman-Lane max-T over ``permutations``; ``report.json`` "nested_scores", one per step);
    "ranking" the old rule, the first candidate of ``rank_candidates`` that "helps" (its
    comparison is still computed and reported).

    ``confirm``: each held-out group run at its fold's parameters before and after an addition
    (:mod:`.confirm`); an effect whose refit does not lower that error is dropped.
    ``refit_refine``: rounds of sequential design of each refit (``calibrate``'s ``refine``), as
    its few new points alone resolve the new parameters: on the stand-in a refit without them
    sat where its surrogate was wrong (check runs 2.2 pp off; with two rounds 0.07 pp).
    ``discriminating_runs``: N > 0 makes the N runs the step's design places where the null and its
    nearest rival differ most, and compares again on them (:mod:`.discriminate`)."""
    from ..shotcrete.job import run_spray
    from .candidates import CANDIDATES

    t_start = time.perf_counter()
    fn = fn or run_spray
    if discriminating_runs < 0:
        raise SettingError("--discriminate", discriminating_runs, "an integer >= 0 (0: plan only)")
    if signature_seeds is not None and signature_seeds < 1:
        raise SettingError("--signature-seeds", signature_seeds, "an integer >= 1")
    if verdict_method not in VERDICT_METHODS:
        raise SettingError("verdict_method", verdict_method, " or ".join(VERDICT_METHODS))
    # not capped by the check seeds: the signature's seeds follow them (check_seeds + 1, ...), so no run
    # is both in a signature and in the residual, and more reference seeds are what finding 9 asks for
    # at least 2 by default: with one, every signature subtracts the same single reference run per
    # group (the audit's finding 9: its noise in every candidate's column, correlated 0.5 between any two)
    n_sig = max(REFERENCE_SEEDS_MIN, check_seeds) if signature_seeds is None else int(signature_seeds)
    if n_sig < REFERENCE_SEEDS_MIN:
        log(
            f"loop: warning: --signature-seeds {n_sig}: one reference run per group, shared by every "
            f"signature (its noise in every candidate's column); {REFERENCE_SEEDS_MIN} or more avoid it"
        )
    candidates = dict(CANDIDATES if candidates is None else candidates)
    forced = check_added(add or [], candidates, recalibrate)
    max_effects = max(max_effects, len(forced))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    store = Path(store) if store else out_dir / "runs"
    if len(groups) < 4:
        raise SettingError(
            "--data", f"{len(groups)} group(s)", "at least 4 design points for the residual analysis"
        )
    params = list(params)
    common = dict(
        emulator=emulator,  # every calibration's surrogate (calibrate --emulator)
        points=points,
        seeds=seeds,
        check_seeds=check_seeds,
        workers=workers,
        dask=dask,
        arch=arch,
        log=log,
        store=store,
        fn=fn,
    )

    def next_signatures(left: dict):
        if not (prefetch and left):
            return None

        def jobs(fitted):
            sj, _, pj, _ = signature_jobs(groups, base, fitted, left, n_sig, arch, first_seed=check_seeds + 1)
            return sj + pj

        return jobs

    borrowed: list = [None, None]  # the latest borrowed standard errors (rebound pp, range mm) and their step

    def borrowed_se(rep):  # one check seed: the spread from the (prefetched) signature runs at the fit
        if check_seeds >= 2:
            return None
        se = replicate_seed_se(groups, base, rep, n_sig, arch, store)
        if se is not None:
            log(
                f"loop: seed spread from the check and signature runs at the fit: se of a check value "
                f"{se[0]:.2f} pp, {se[1]:.1f} mm"
            )
            borrowed[:] = [se, len(selected)]
        return se

    def struct(rep):  # the structure test, each group weighed by its class's noise where it is measured
        nz = fit_noise(groups, base, rep["fitted"], check_seeds, n_sig, measurement_sd, arch, store)
        return structure(groups, rep, measurement_sd, seed_se=borrowed_se(rep), noise=nz)

    selected: list[str] = []
    nested_scores: list[dict] = []
    power = None
    if power_trials < 0:
        raise SettingError("--power-trials", power_trials, "an integer >= 0 (0: no power estimate)")
    log(f"loop: base calibration ({', '.join(p.name for p in params)})")
    rep = calibrate(
        groups,
        base,
        out_dir / "base",
        params=params,
        keep_surrogates=True,
        extra_jobs=next_signatures(candidates if max_effects >= 1 else {}),
        **common,
    )
    base_rep = rep
    history = [
        {
            "step": 0,
            "added": None,
            "params": [p.name for p in params],
            "error": _errors(rep),
            "structure": struct(rep),
            "fitted": rep["fitted"],
        }
    ]
    traced: list[str] = []
    all_candidates: list[dict] = []
    while len(selected) < max_effects:
        st = history[-1]["structure"]
        force = forced[len(selected)] if len(selected) < len(forced) else None
        if not st["beyond_noise"] and force is None:
            log("loop: the residual shows no structure beyond the seed spread; nothing to add")
            break
        left = {k: c for k, c in candidates.items() if k not in selected}
        if not left:
            break
        base_rows = rep["groups"]
        log(f"loop: signatures of {', '.join(left)}")
        signatures, sig_ends = candidate_signatures(
            groups,
            base,
            rep["fitted"],
            left,
            n_sig,
            arch,
            store,
            workers=workers,
            dask=dask,
            log=log,
            fn=fn,
            first_seed=check_seeds + 1,
        )
        J = surrogate_jacobian(rep["_surrogates"], groups, np.array(rep["_u_star"]))
        st_sigma = [history[-1]["structure"][k]["sigma"] for _, k, _ in OUTPUTS]
        one_sided = _one_sided(sig_ends)
        bounds = {nm: amplitude_bounds(left[nm], sig_ends[nm]) for nm in left}
        ranked = rank_candidates(
            groups,
            base_rows,
            J,
            signatures,
            penalty=penalty,
            alpha=alpha,
            sigma=st_sigma,
            one_sided=one_sided,
            bounds=bounds,
        )
        # sigma per group: its aggregate class's seed sd over every run at the fit, robust, + measurement sd
        noise = fit_noise(groups, base, rep["fitted"], check_seeds, n_sig, measurement_sd, arch, store)
        sig = noise["sigma"] if noise["usable"] else st_sigma
        args = (groups, base_rows, J, signatures, bounds, sig, null, permutations, alpha)
        nested = loop_comparison(*args, sigma_source=noise["source"] if noise["usable"] else None)
        dargs = (nested, noise, measurement_sd, check_seeds)  # where more runs would tell (design.py)
        d0 = discriminating_design(
            groups, base_rows, J, signatures, bounds, *dargs, discriminating_runs or 16
        )
        if discriminating_runs > 0 and d0 and d0["runs"]:  # make the planned runs, compare on them
            sargs = (groups, base, rep["fitted"], nested | {"design": d0}, J, signatures, bounds, n_sig)
            nested = discriminate(*sargs, measurement_sd, permutations, alpha, **common)
            noise = nested["noise"]
        nested["design"] = d0
        nested["noise"] = noise
        nested["step"] = len(selected) + 1
        nested_scores.append(nested)
        for c in ranked:
            c["nested_accepted"] = c["name"] == nested["accepted"]
            c["familywise_p"] = nested["familywise"]["adjusted_p"][c["name"]]
            c["nested_model_loo_score"] = nested["models"][with_null(c["name"], nested)]["loo_score"]
            c["amplitude_bounds"] = {k: list(v) for k, v in bounds[c["name"]].items()}
        for c in ranked:
            c["step"] = len(selected) + 1
            c["signature"] = signature_entries(groups, sig_ends[c["name"]])
        all_candidates += ranked
        if power_trials > 0 and not selected:
            power = loop_power(
                groups,
                J,
                signatures,
                st,
                n_sig,
                check_seeds,
                measurement_sd,
                power_trials,
                penalty,
                alpha,
                out_dir,
                log,
                one_sided,
            )
        if verdict_method == "nested":
            best = next((c for c in ranked if c["name"] == nested["accepted"]), None)
        else:
            best = next((c for c in ranked if c["helps"]), None)
        nn = nested["nested"]
        log(
            f"loop: nested leave-one-group-out (sigma units): {nested['null_model']} "
            f"{nn['null_score']:.3f}, selection {nn['selection_score']:.3f} (gain {nn['gain']:.3f} +- "
            f"{nn['gain_se']:.3f}), chosen {nested['choice'] or 'none'}, family-wise p "
            + ", ".join(f"{k} {v:.3f}" for k, v in nested["familywise"]["adjusted_p"].items())
            + f"; accepted: {nested['accepted'] or 'none'}"
        )
        log(
            "loop: candidates "
            + "; ".join(
                f"{c['name']}: LOO gain {c['gain']:.3f} (penalised {c['penalised_gain']:.3f}),"
                f" p {c['p_value']:.3f}"
                for c in ranked
            )
        )
        if force is not None:
            best = next(c for c in ranked if c["name"] == force)
            best["forced"] = True
            log(
                f"loop: adding {force} as asked (--add; it "
                f"{'helps' if best['helps'] else 'does not pass the ranking'})"
            )
        if best is None:
            log("loop: no candidate explains the residual")
            break
        name = best["name"]
        if not recalibrate and force is None:  # rank only: the residual is traced, the effect not yet added
            traced.append(name)
            log(f"loop: the residual is traced to {name}; not recalibrated (--rank-only)")
            break
        new_params = params + [Param(s, *_bounds(candidates[name], s)) for s in candidates[name].ranges]
        given = refit_given_trials(rep, candidates[name])
        n_new = refit_points(points, len(candidates[name].ranges), len(given))
        log(
            f"loop: adding {name}; recalibrating {', '.join(p.name for p in new_params)} ({n_new} new design "
            f"points, and the {len(given)} of the last calibration with {name} off)"
        )
        after = {k: c for k, c in left.items() if k != name} if len(selected) + 1 < max_effects else {}
        rep = calibrate(
            groups,
            base,
            out_dir / f"step_{len(selected) + 1}_{name}",
            params=new_params,
            keep_surrogates=True,
            given_trials=given,
            extra_jobs=next_signatures(after),
            refine=refit_refine if check_seeds >= seeds else 0,
            **(common | {"points": n_new}),
        )
        selected.append(name)
        params = new_params
        best["selected"] = True
        history.append(
            {
                "step": len(selected),
                "added": name,
                "params": [p.name for p in params],
                "error": _errors(rep),
                "structure": struct(rep),
                "fitted": rep["fitted"],
                "fitted_uncertainty": rep["fitted_uncertainty"],
            }
        )
    confirmation = None  # the before/after measured by the simulator at each fold (confirm.py)
    if selected and confirm:
        kw = {"workers": workers, "dask": dask, "log": log, "fn": fn}
        confirmation = confirm_selection(
            groups, base, base_rep, rep, nested_scores, history, forced, check_seeds, arch, store, **kw
        )
        log("loop: " + confirmation_line(confirmation))
    dropped = list(selected) if confirmation is not None and confirmation["dropped"] else []
    if dropped:
        selected = []
    final = history[0] if dropped else history[-1]
    if not history[0]["structure"]["beyond_noise"]:
        verdict = "explained"
    elif not selected and not traced:
        verdict = "unexplained"
    elif not selected:
        verdict = "partly explained"  # traced to a candidate, not confirmed by recalibration
    elif final["structure"]["beyond_noise"]:
        verdict = "partly explained"
    else:
        verdict = "explained"
    b_err, f_err = history[0]["error"], final["error"]

    spread, spread_source = seed_spread(rep, borrowed, len(groups), check_seeds + n_sig - 1, len(selected))
    gains = out_of_sample_gain(selected, nested_scores)
    report = {
        "base_error": b_err,
        "final_error": f_err,
        "selected_effects": selected,
        "dropped_effects": dropped,
        "confirmation": confirmation,
        "verdict": verdict,
        "traced_to": traced,
        "recalibrated": bool(recalibrate or forced),
        "forced": forced,
        "candidates": [{k: v for k, v in c.items()} for c in all_candidates],
        # out of sample, paired over the groups, against its standard error (gain.py; was in-sample MAE
        # against one group's half-width)
        "gain_exceeds_seed_spread": gain_exceeds(gains),
        "gain_exceeds_seed_spread_basis": BASIS,
        "out_of_sample_gain": gains,
        "seed_spread_ci95": spread,
        "seed_spread_source": spread_source,
        "history": history,
        "groups": [dict(g) for g in groups],
        "base_residuals": {
            g["group"]: {
                "rebound_pp": g["rebound_pct"] - r["rebound_pct"],
                "range_mm": g["spray_range_mm"] - r["spray_range_mm"],
            }
            for g, r in zip(groups, base_rep["groups"])
        },
        "final_fitted": final["fitted"],
        "final_fitted_uncertainty": final.get("fitted_uncertainty", rep["fitted_uncertainty"]),
        "power": power,
        "verdict_method": METHOD
        if verdict_method == "nested"
        else "ranking (penalised LOO gain > 0, p < alpha)",
        "nested_scores": nested_scores,
        "verdict_reason": nested_scores[-1]["summary"] if nested_scores else None,
        # every run the loop used, stored before or run now, with its own wall time on one core
        "cost": ledger_cost(current_ledger())
        | {"elapsed_s": time.perf_counter() - t_start, "workers": "dask" if dask is not None else workers},
        "settings": {
            "points": points,
            "seeds": seeds,
            "check_seeds": check_seeds,
            "max_effects": max_effects,
            "penalty": penalty,
            "alpha": alpha,
            "measurement_sd": list(measurement_sd),
            "measurement_sd_estimate": measurement_sd_estimate,  # --measurement-sd interactions
            "signature_seeds": n_sig,
            "reference_runs_per_group": n_sig,
            "verdict_method": verdict_method,
            "null": null,
            "permutations": permutations,
            "discriminating_runs": discriminating_runs,
            "emulator": emulator,
        },
    }
    (out_dir / "report.json").write_text(json.dumps(report, indent=1, default=float))
    (out_dir / "report.md").write_text(_markdown(report))
    _plots(report, base_rep, rep, groups, out_dir)
    return report


__all__ = ["check_added", "refit_given_trials", "refit_points", "run_loop"]
