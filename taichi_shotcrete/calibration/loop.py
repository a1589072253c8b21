"""Close the loop with measured data: residual, trace it to a missing effect, add it.

``shotcrete loop --data CSV --out DIR`` does, in order:

1. **Base calibration** of the paper's physics (:func:`.calibrate.calibrate`, default
   parameters) and the residual per group and output, r = measured - model (model: the
   check runs' mean at the fitted parameters, with its 95 % CI over seeds).
2. **Structure.**  Per output, the residuals regressed on the design factors (aggregate
   size, distance, angle) with an F test, and the residuals against the seed spread
   (chi-square of r / standard error of the model mean).  The model's seed spread is the
   only noise known; the measurement's own scatter is not in the data.
3. **Signatures.**  For each candidate effect (:data:`taichi_shotcrete.effects.CANDIDATES`)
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
   range keeps a_s >= 0: the opposite of its signature is nothing it can do); its gain is the base model's LOO
   error (J dp only) minus its own; a penalty of ``penalty`` x (base error) per extra
   parameter is subtracted; its p value is the share
   of 400 random permutations of its signatures over the groups that gain at least as
   much (a structured signature must beat the same numbers in random places).
5. **Add the best** candidate whose penalised gain is > 0 and p < ``alpha``: recalibrate
   with the base parameters and the candidate's settings (their plausible ranges as
   bounds; the design takes over the last calibration's design points and fit with the
   effect off, whose runs are stored, and adds ``refit_points`` new Sobol points), report
   the error before and after (in sample and LOO, both outputs), whether
   the gain exceeds the seed spread, and the fitted effect parameters with jackknife
   uncertainty.  Repeat while a candidate still helps (``max_effects``).

Verdict: ``"explained"`` when the final residual has no structure left (F test and
chi-square not significant) — including when the base model had none to begin with —
``"partly explained"`` when an effect was added but structure remains, ``"unexplained"``
when the residual has structure and no candidate explains it.
"""

from __future__ import annotations

import functools
import json
import math
import time
from pathlib import Path

import numpy as np

from ..errors import SettingError
from .calibrate import DEFAULT_PARAMS, RANGE_SCALE_MM, REBOUND_SCALE_PP, Param, calibrate
from ..batch.executor import Job, current_ledger, ledger_cost, record_runs, run_jobs, stored_result
from ..batch.field import fitted_config, group_config
from ..shotcrete.settings import SprayConfig

OUTPUTS = (("rebound_pct", "rebound_pp", REBOUND_SCALE_PP), ("spray_range_mm", "range_mm", RANGE_SCALE_MM))
FACTORS = ("aggregate_mm", "spray_distance_m", "contraction_angle_deg")


def _errors(rep: dict) -> dict:
    return {"in_sample": {"rebound_pp": rep["in_sample_mae_rebound_pp"], "range_mm": rep["in_sample_mae_range_mm"]},
            "loo": {"rebound_pp": rep["loo_mae_rebound_pp"], "range_mm": rep["loo_mae_range_mm"]}}


MEASUREMENT_SD = (0.3, 3.0)  # assumed sd of a measured group value: rebound [pp], range [mm]


def pooled_seed_se(rep: dict, key: str) -> float:
    """Standard error of the check runs' mean of output ``key``, from their 95 % half-widths
    (Student t), pooled over the groups (root mean square); NaN with one check seed (not
    measured: the chi-square test is then skipped, not run against the measurement sd alone,
    which would call any residual structure)."""
    from scipy import stats

    n = rep["design"]["check_seeds"]
    if n < 2:
        return float("nan")
    h = np.array([row[key + "_ci95"] for row in rep["groups"]])
    return float(np.sqrt(np.nanmean((h / stats.t.ppf(0.975, n - 1)) ** 2)))


def replicate_seed_se(groups: list[dict], base: SprayConfig, rep: dict, n_sig: int, arch: str, store) -> list | None:
    """Standard error of the check runs' mean (rebound pp, range mm) from every stored run at
    the fit: the check runs (seeds 1..C) and the signature's runs without an effect (seeds
    C+1..C+``n_sig``, same settings, other packings); the per-group sample variances are
    pooled, se = sd / sqrt(C).  None unless all of them are in ``store`` (they are when the
    signature runs were prefetched).  The loop uses it with one check seed, whose own spread
    is not measured."""
    C = rep["design"]["check_seeds"]
    var = {k: [] for k, _, _ in OUTPUTS}
    for g in groups:
        cfg = fitted_config(base, g, rep["fitted"]).as_dict()
        vals = [stored_result(store, Job(cfg, sd, arch)) for sd in range(1, C + n_sig + 1)]
        if any(v is None for v in vals):
            return None
        for k in var:
            x = np.array([v[k] for v in vals], dtype=float)
            if len(x) < 2 or not np.all(np.isfinite(x)):
                return None
            var[k].append(x.var(ddof=1))
    return [float(math.sqrt(np.mean(var[k]) / C)) for k, _, _ in OUTPUTS]


# where a spread comes from when the check has one seed per group and replicates at the fit are borrowed
BORROWED_SOURCE = "check runs and the signature's runs at the fit"


def structure(groups: list[dict], rep: dict, measurement_sd=MEASUREMENT_SD, seed_se=None, J=None) -> dict:
    """Is there structure in the residuals beyond noise?

    The residual r (measured - model, per group and output) is first cleared of what
    re-tuning the fitted parameters could still remove (its least-squares projection on
    their sensitivities J, each output weighted by 1 / sigma when sigma is known), leaving
    r_perp.  Then per output: an F test of r_perp on the three design factors, and a chi-square of r_perp / sigma with n - d/2 degrees of
    freedom, sigma^2 = (standard error of the model's mean over seeds, pooled over the
    groups)^2 + (``measurement_sd``)^2.  The data do not carry their own scatter, so the
    measurement's sd is an assumption (default 0.3 pp and 3 mm for a mean of 10 field
    tests; ``--measurement-sd``).  Beyond noise: F p < 0.05 or chi-square p < 0.01 for
    either output (the F test alone with one check seed, whose spread is not measured,
    unless ``seed_se`` gives it: the standard errors, rebound pp and range mm, of the check
    mean from replicates elsewhere, ``replicate_seed_se``).  ``J``: the sensitivities, when
    already computed (else from ``rep``'s surrogates, if it kept them)."""
    from scipy import stats

    n = len(groups)
    r = np.array([[g[k] - row[k] for k, _, _ in OUTPUTS] for g, row in zip(groups, rep["groups"])])
    se_used = [float(seed_se[oi]) if seed_se is not None else pooled_seed_se(rep, key)
               for oi, (key, _, _) in enumerate(OUTPUTS)]
    sig = [math.hypot(e, measurement_sd[oi]) for oi, e in enumerate(se_used)]
    rs = _stack(r)
    d = 0
    if J is None and "_surrogates" in rep:
        J = surrogate_jacobian(rep["_surrogates"], groups, np.array(rep["_u_star"]))
    if J is not None:
        d = J.shape[1]
        # weighted by 1 / sigma of each output where the spread is known (generalised least squares): with the
        # calibration's weights the projection fitted the noisier output and moved the other's residual, and pure
        # noise came out beyond noise in 41 % of trials at the default preset (rebound chi-square; power.py)
        w = rank_units(sig)[0]
        wv = np.ones(2 * n) if w is None else np.repeat(w, n)
        x, *_ = np.linalg.lstsq(J * wv[:, None], rs * wv, rcond=None)
        rs = rs - J @ x
    r_perp = np.column_stack([rs[:n] * REBOUND_SCALE_PP, rs[n:] * RANGE_SCALE_MM])
    out = {"projected_out_parameters": d}
    for oi, (key, name, _) in enumerate(OUTPUTS):
        rr = r_perp[:, oi]
        se = sig[oi] * np.ones(n)
        res = {"sigma": float(se[0]), "seed_se": float(se_used[oi]), "seed_spread_measured": bool(np.isfinite(se[0])),
               "seed_spread_source": "check runs" if seed_se is None else BORROWED_SOURCE,
               "residual": r[:, oi].tolist(), "residual_after_retuning": rr.tolist(), "mean": float(r[:, oi].mean()),
               "mae": float(np.abs(r[:, oi]).mean())}
        X = np.column_stack([np.ones(n)] + [[g[f] for g in groups] for f in FACTORS])
        Xs = X[:, [0] + [k for k in range(1, 4) if np.ptp(X[:, k]) > 0]]
        p = Xs.shape[1] - 1
        if n - p - 1 >= 1 and p >= 1:
            coef, *_ = np.linalg.lstsq(Xs, rr, rcond=None)
            sse = float(((Xs @ coef - rr) ** 2).sum())
            sst = float(((rr - rr.mean()) ** 2).sum())
            F = ((sst - sse) / p) / (sse / (n - p - 1)) if sse > 0 else math.inf
            res["factor_r2"] = 1 - sse / sst if sst > 0 else 0.0
            res["factor_p"] = float(stats.f.sf(F, p, n - p - 1)) if math.isfinite(F) else 0.0
        else:
            res["factor_r2"], res["factor_p"] = float("nan"), 1.0
        dof = max(1.0, n - d / 2)
        if np.all(np.isfinite(se)) and np.all(se > 0):
            chi2 = float(((rr / se) ** 2).sum())
            res["chi2"], res["chi2_dof"], res["chi2_p"] = chi2, dof, float(stats.chi2.sf(chi2, dof))
        else:
            res["chi2"], res["chi2_dof"], res["chi2_p"] = float("nan"), dof, float("nan")
        res["beyond_noise"] = bool(res["factor_p"] < 0.05 or (np.isfinite(res["chi2_p"]) and res["chi2_p"] < 0.01))
        out[name] = res
    out["beyond_noise"] = any(out[nm]["beyond_noise"] for _, nm, _ in OUTPUTS)
    return out


def _stack(per_group: np.ndarray) -> np.ndarray:
    """(groups, 2 outputs) -> weighted vector (rebound / 1 pp, range / 10 mm)."""
    return np.concatenate([per_group[:, 0] / REBOUND_SCALE_PP, per_group[:, 1] / RANGE_SCALE_MM])


def _fit(A: np.ndarray, r: np.ndarray, nonneg=()) -> np.ndarray:
    """Least squares r ~ A x with x[k] >= 0 for k in ``nonneg``: the columns whose coefficient
    comes out negative are held at 0 and the rest refitted, until none is (exact for one
    such column, which is every candidate's case but the cushion's and the angle's)."""
    free = np.ones(A.shape[1], dtype=bool)
    while True:
        x = np.zeros(A.shape[1])
        if free.any():
            x[free] = np.linalg.lstsq(A[:, free], r, rcond=None)[0]
        bad = [k for k in nonneg if free[k] and x[k] < 0]
        if not bad:
            return x
        free[bad] = False


def _loo(r: np.ndarray, A: np.ndarray, n: int, nonneg=()) -> tuple[float, np.ndarray]:
    """Leave-one-group-out fit of r ~ A x (both outputs of a group left out together; x[k] >=
    0 for k in ``nonneg``); returns the weighted MAE and the per-group, per-output absolute errors."""
    err = np.zeros((n, 2))
    for k in range(n):
        test = np.array([k, k + n])
        train = np.setdiff1d(np.arange(2 * n), test)
        if A.shape[1]:
            x = _fit(A[train], r[train], nonneg)
            pred = A[test] @ x
        else:
            pred = np.zeros(2)
        err[k] = np.abs(r[test] - pred)
    return float(err.mean()), err


def rank_units(sigma) -> tuple[np.ndarray | None, str]:
    """The ranking's units per output: (weights on the calibration's stacked units, or None for
    those, and their name).  With ``sigma`` (rebound pp, range mm) finite and > 0, each output
    in units of its own sigma, so that each counts by its precision (the structure test's
    weighting); else the calibration's 1 pp and 10 mm."""
    if sigma is not None and all(np.isfinite(sigma)) and min(sigma) > 0:
        return np.array([REBOUND_SCALE_PP / sigma[0], RANGE_SCALE_MM / sigma[1]]), \
            f"sigma ({sigma[0]:.2f} pp, {sigma[1]:.1f} mm)"
    return None, f"calibration ({REBOUND_SCALE_PP:g} pp, {RANGE_SCALE_MM:g} mm)"


def rank_candidates(groups: list[dict], base_rows: list[dict], J: np.ndarray, signatures: dict,
                    penalty: float = 0.1, alpha: float = 0.05, permutations: int = 400, seed: int = 0,
                    sigma=None, one_sided: dict | None = None) -> list[dict]:
    """Score every candidate (see the module docstring, step 4).  ``signatures``: name ->
    {setting: array (groups, 2)}; ``J``: array (2 groups, base parameters); ``sigma``: the
    noise sd of a residual, rebound pp and range mm (the units of ``rank_units``);
    ``one_sided``: name -> the settings whose "off" is an end of their range, whose amplitude
    is held >= 0 (a negative one is an effect the candidate cannot make: a negative rolling
    friction or air speed)."""
    n = len(groups)
    w, units = rank_units(sigma)
    wv = np.ones(2 * n) if w is None else np.repeat(w, n)
    r = wv * _stack(np.array([[g["rebound_pct"] - b["rebound_pct"], g["spray_range_mm"] - b["spray_range_mm"]]
                              for g, b in zip(groups, base_rows)]))
    J = J * wv[:, None]
    base_score, _ = _loo(r, J, n)
    out = []
    for name, sig in signatures.items():
        rng = np.random.default_rng(seed)  # the same permutations for every candidate: its p is its own
        S = np.column_stack([wv * _stack(np.asarray(s)) for s in sig.values()])
        A = np.column_stack([J, S])
        nonneg = [J.shape[1] + i for i, st in enumerate(sig) if st in (one_sided or {}).get(name, ())]
        score, err = _loo(r, A, n, nonneg)
        x = _fit(A, r, nonneg)
        gain = base_score - score
        pen = penalty * base_score * S.shape[1]
        count = 0
        for _ in range(permutations):
            perm = rng.permutation(n)
            Sp = np.concatenate([S[:n][perm], S[n:][perm]])
            sp, _ = _loo(r, np.column_stack([J, Sp]), n, nonneg)
            count += (base_score - sp) >= gain
        p = (count + 1) / (permutations + 1)
        amps = {s: float(a) for s, a in zip(sig, x[J.shape[1]:])}
        out.append({"name": name, "loo_score": score, "base_loo_score": base_score, "gain": gain, "penalty": pen,
                    "penalised_gain": gain - pen, "p_value": float(p), "amplitudes": amps, "score_units": units,
                    "helps": bool(gain - pen > 0 and p < alpha)})
    out.sort(key=lambda c: -c["penalised_gain"])
    return out


def surrogate_jacobian(surr: dict, groups: list[dict], u_star: np.ndarray, h: float = 0.05) -> np.ndarray:
    d = len(u_star)
    J = np.zeros((2 * len(groups), d))
    for k in range(d):
        up, dn = u_star.copy(), u_star.copy()
        up[k] = min(1.0, up[k] + h)
        dn[k] = max(0.0, dn[k] - h)
        for gi, g in enumerate(groups):
            for oi, (key, _, scale) in enumerate(OUTPUTS):
                s = surr[(g["group"], key)]
                J[oi * len(groups) + gi, k] = (s(up)[0] - s(dn)[0]) / (up[k] - dn[k]) / scale
    return J


def signature_values(c) -> dict:
    """The values each setting of candidate ``c`` is run at for its signature: the end of its
    plausible range farthest from "off", and, where "off" lies inside the range (an effect
    that can act either way, such as the cushion's wall/fresh-concrete ratios), the other end
    too.  Setting -> tuple, farthest end first."""
    out = {}
    for s, (lo, hi) in c.ranges.items():
        off = c.off[s]
        far, near = (hi, lo) if abs(hi - off) >= abs(lo - off) else (lo, hi)
        out[s] = (far, near) if lo < off < hi else (far,)
    return out


def signature_jobs(groups: list[dict], base: SprayConfig, fitted: dict, candidates: dict, n_sig: int,
                   arch: str, first_seed: int = 1) -> tuple[list[Job], list[tuple], list[Job], dict]:
    """The runs of step 3 (see ``candidate_signatures``): (runs with a candidate's setting,
    their (name, setting, value, group) index, the paired runs at the fit, values: name ->
    ``signature_values``).  They depend on the fit only, so the loop can run them beside the
    check runs that decide whether they are needed."""
    fitted_cfgs = {g["group"]: fitted_config(base, g, fitted) for g in groups}
    sig_values = {name: signature_values(c) for name, c in candidates.items()}
    sig_jobs, sig_index = [], []
    for name, c in candidates.items():
        for s in c.ranges:
            for v in sig_values[name][s]:
                for g in groups:
                    for sd in range(first_seed, first_seed + n_sig):
                        sig_jobs.append(Job(fitted_cfgs[g["group"]].with_settings({s: v}).as_dict(), sd, arch,
                                            tag={"phase": "signature", "effect": name, "setting": s,
                                                 "group": g["group"]}))
                        sig_index.append((name, s, v, g["group"]))
    pjobs = [Job(fitted_cfgs[g["group"]].as_dict(), sd, arch, tag={"phase": "signature-off", "group": g["group"]})
             for g in groups for sd in range(first_seed, first_seed + n_sig)]
    return sig_jobs, sig_index, pjobs, sig_values


def candidate_signatures(groups: list[dict], base: SprayConfig, fitted: dict, candidates: dict, n_sig: int,
                         arch: str, store, workers: int = 2, dask=None, log=print, fn=None,
                         first_seed: int = 1) -> tuple[dict, dict]:
    """Step 3: every candidate's signature at the base fit (module docstring).

    Each setting of each candidate is run, per group, at the values of
    ``signature_values`` with seeds ``first_seed`` .. ``first_seed + n_sig - 1``, and paired
    with runs at the fit with the same seeds (same packings); callers start after the check
    runs' seeds, so no run is both in a signature and in the residual.  Returns (signatures:
    name -> {setting: array (groups, 2), rebound pp and range mm}, ends: name -> {setting:
    {value: array (groups, 2) of with - without}}).  A setting run at one end has that end's
    with - without as its signature; one run at both ends (off inside the range) the change
    from the low end to the high end, the secant over its plausible range, so an effect that
    acts only on one side of "off" is seen whichever side that is."""
    from ..batch.executor import run_spray

    fn = fn or run_spray
    sig_jobs, sig_index, pjobs, sig_values = signature_jobs(groups, base, fitted, candidates, n_sig, arch, first_seed)
    # one batch, so that no worker waits for the slowest run of a first half
    res = run_jobs(sig_jobs + pjobs, store, workers=workers, dask=dask, log=log,
                   label="signature runs (with and without the effect)", fn=fn)
    sres, pres = res[:len(sig_jobs)], res[len(sig_jobs):]
    paired = {}
    for g in groups:
        rr = [r for j, r in zip(pjobs, pres) if j.tag["group"] == g["group"]]
        paired[g["group"]] = (np.mean([x["rebound_pct"] for x in rr]), np.mean([x["spray_range_mm"] for x in rr]))
    acc: dict = {}
    for key, r in zip(sig_index, sres):
        acc.setdefault(key, []).append(r)
    signatures, ends = {}, {}
    for name, c in candidates.items():
        signatures[name], ends[name] = {}, {}
        for s in c.ranges:
            per_end = {}
            for v in sig_values[name][s]:
                arr = []
                for g in groups:
                    rr = acc[(name, s, v, g["group"])]
                    b0 = paired[g["group"]]
                    arr.append([np.mean([x["rebound_pct"] for x in rr]) - b0[0],
                                np.mean([x["spray_range_mm"] for x in rr]) - b0[1]])
                per_end[v] = np.array(arr)
            ends[name][s] = per_end
            if len(per_end) == 1:
                signatures[name][s] = next(iter(per_end.values()))
            else:
                lo, hi = sorted(per_end)
                signatures[name][s] = per_end[hi] - per_end[lo]
    return signatures, ends


def _per_group(groups: list[dict], a: np.ndarray) -> dict:
    return {str(g["group"]): {"rebound_pp": float(x[0]), "range_mm": float(x[1])} for g, x in zip(groups, a)}


def check_added(names: list[str], candidates: dict, recalibrate: bool = True) -> list[str]:
    """The effects of ``--add`` (``names``, in order), refused before any run unless each is one
    of ``candidates``, named once, and the loop recalibrates."""
    from ..materials import did_you_mean

    if len(set(names)) != len(names):
        raise SettingError("--add", ",".join(names), "one or more candidate names, each once")
    for n in names:
        if n not in candidates:
            raise SettingError("--add", n, "one of the candidates tried: " + ", ".join(candidates),
                               did_you_mean(n, candidates))
    if names and not recalibrate:
        raise SettingError("--add", ",".join(names), "not with --rank-only (an added effect is recalibrated)")
    return list(names)


def _counting_runs(f):
    """Run ``f`` inside its own run ledger (``executor.record_runs``), which the report reads."""
    @functools.wraps(f)
    def counted(*args, **kwargs):
        with record_runs():
            return f(*args, **kwargs)
    return counted


@_counting_runs
def run_loop(groups: list[dict], base: SprayConfig, out_dir, params=DEFAULT_PARAMS, candidates=None,
             points: int = 8, seeds: int = 1, check_seeds: int = 3, max_effects: int = 2, penalty: float = 0.1,
             alpha: float = 0.05, workers: int = 2, dask=None, arch: str = "cpu", log=print, store=None,
             fn=None, measurement_sd=MEASUREMENT_SD, signature_seeds: int | None = None,
             recalibrate: bool = True, prefetch: bool = True, add: list[str] | None = None,
             power_trials: int = 0) -> dict:
    """The loop of the module docstring; writes ``out_dir``/report.json, report.md and plots.

    ``prefetch``: each calibration's check runs share one batch with the runs of the next
    signature step (they depend on the fit only), so that no worker waits for the slowest
    check run; they are wasted when the check finds nothing beyond noise.

    ``add``: candidate names to add in this order (a user's hypothesis), each recalibrated as a
    selected one is, whatever the structure test and the ranking say (both are still run and
    reported, and ``report.json`` lists them under ``forced``); after them the loop goes on as
    usual while ``max_effects`` allows.

    ``power_trials``: with N > 0, after the first ranking, how strong each candidate's effect
    must be for the loop to find it, from N synthetic residuals per case built on the measured
    signatures and seed spread (:mod:`.power`; no new runs): ``out_dir``/power.md, power.csv,
    power_exact.png, power_noisy.png and ``report.json`` "power"."""
    from .candidates import CANDIDATES
    from ..batch.executor import run_spray

    t_start = time.perf_counter()
    fn = fn or run_spray
    n_sig = check_seeds if signature_seeds is None else max(1, min(signature_seeds, check_seeds))
    candidates = dict(CANDIDATES if candidates is None else candidates)
    forced = check_added(add or [], candidates, recalibrate)
    max_effects = max(max_effects, len(forced))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    store = Path(store) if store else out_dir / "runs"
    if len(groups) < 4:
        raise SettingError("--data", f"{len(groups)} group(s)", "at least 4 design points for the residual analysis")
    params = list(params)
    common = dict(points=points, seeds=seeds, check_seeds=check_seeds, workers=workers, dask=dask, arch=arch,
                  log=log, store=store, fn=fn)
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
            log(f"loop: seed spread from the check and signature runs at the fit: se of a check value "
                f"{se[0]:.2f} pp, {se[1]:.1f} mm")
            borrowed[:] = [se, len(selected)]
        return se

    selected: list[str] = []
    power = None
    if power_trials < 0:
        raise SettingError("--power-trials", power_trials, "an integer >= 0 (0: no power estimate)")
    log(f"loop: base calibration ({', '.join(p.name for p in params)})")
    rep = calibrate(groups, base, out_dir / "base", params=params, keep_surrogates=True,
                    extra_jobs=next_signatures(candidates if max_effects >= 1 else {}), **common)
    base_rep = rep
    history = [{"step": 0, "added": None, "params": [p.name for p in params], "error": _errors(rep),
                "structure": structure(groups, rep, measurement_sd, seed_se=borrowed_se(rep)), "fitted": rep["fitted"]}]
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
        signatures, sig_ends = candidate_signatures(groups, base, rep["fitted"], left, n_sig, arch, store,
                                                      workers=workers, dask=dask, log=log, fn=fn,
                                                      first_seed=check_seeds + 1)
        J = surrogate_jacobian(rep["_surrogates"], groups, np.array(rep["_u_star"]))
        st_sigma = [history[-1]["structure"][k]["sigma"] for _, k, _ in OUTPUTS]
        one_sided = _one_sided(sig_ends)
        ranked = rank_candidates(groups, base_rows, J, signatures, penalty=penalty, alpha=alpha, sigma=st_sigma,
                                 one_sided=one_sided)
        for c in ranked:
            c["step"] = len(selected) + 1
            c["signature"] = {}
            for s, per_end in sig_ends[c["name"]].items():
                ends = [{"value": float(v), "per_group": _per_group(groups, a)} for v, a in per_end.items()]
                c["signature"][s] = ends[0] | {  # the end farthest from off first (the keys before the ends were run)
                    "ends": ends, "ranked_on": ("with - without at the value" if len(ends) == 1 else
                                                f"the change from {min(per_end):g} to {max(per_end):g} (both ends)")}
        all_candidates += ranked
        if power_trials > 0 and not selected:
            power = _power(groups, J, signatures, st, n_sig, check_seeds, measurement_sd, power_trials,
                           penalty, alpha, out_dir, log, one_sided)
        best = next((c for c in ranked if c["helps"]), None)
        log("loop: candidates " + "; ".join(f"{c['name']}: LOO gain {c['gain']:.3f} (penalised {c['penalised_gain']:.3f}),"
                                             f" p {c['p_value']:.3f}" for c in ranked))
        if force is not None:
            best = next(c for c in ranked if c["name"] == force)
            best["forced"] = True
            log(f"loop: adding {force} as asked (--add; it {'helps' if best['helps'] else 'does not pass the ranking'})")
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
        log(f"loop: adding {name}; recalibrating {', '.join(p.name for p in new_params)} ({n_new} new design "
            f"points, and the {len(given)} of the last calibration with {name} off)")
        after = {k: c for k, c in left.items() if k != name} if len(selected) + 1 < max_effects else {}
        rep = calibrate(groups, base, out_dir / f"step_{len(selected) + 1}_{name}", params=new_params,
                        keep_surrogates=True, given_trials=given, extra_jobs=next_signatures(after),
                        **(common | {"points": n_new}))
        selected.append(name)
        params = new_params
        best["selected"] = True
        history.append({"step": len(selected), "added": name, "params": [p.name for p in params],
                        "error": _errors(rep), "structure": structure(groups, rep, measurement_sd, seed_se=borrowed_se(rep)),
                        "fitted": rep["fitted"],
                        "fitted_uncertainty": rep["fitted_uncertainty"]})
    final = history[-1]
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
    def mean_ci(key):  # None with one check seed: no spread measured, so no gain can be said to exceed it
        h = [r[key] for r in rep["groups"] if np.isfinite(r[key])]
        return float(np.mean(h)) if h else None

    spread = {"rebound_pp": mean_ci("rebound_pct_ci95"), "range_mm": mean_ci("spray_range_mm_ci95")}
    spread_source = "check runs"
    if None in spread.values() and borrowed[0] is not None:
        # one check seed: the half-width from the pooled replicates at the latest fit that had them (Student t with
        # the pooled degrees of freedom, groups x (check + signature seeds - 1))
        from scipy import stats

        t = float(stats.t.ppf(0.975, len(groups) * (check_seeds + n_sig - 1)))
        spread = {"rebound_pp": t * borrowed[0][0], "range_mm": t * borrowed[0][1]}
        spread_source = BORROWED_SOURCE + ("" if borrowed[1] == len(selected) else f" of step {borrowed[1]}")
    report = {
        "base_error": b_err, "final_error": f_err, "selected_effects": selected, "verdict": verdict,
        "traced_to": traced, "recalibrated": bool(recalibrate or forced), "forced": forced,
        "candidates": [{k: v for k, v in c.items()} for c in all_candidates],
        "gain_exceeds_seed_spread": {k: None if spread[k] is None else bool(b_err["in_sample"][k] - f_err["in_sample"][k]
                                                                            > spread[k]) for k in spread},
        "seed_spread_ci95": spread, "seed_spread_source": spread_source if spread["rebound_pp"] is not None else None,
        "history": history, "groups": [dict(g) for g in groups],
        "base_residuals": {g["group"]: {"rebound_pp": g["rebound_pct"] - r["rebound_pct"],
                                        "range_mm": g["spray_range_mm"] - r["spray_range_mm"]}
                           for g, r in zip(groups, base_rep["groups"])},
        "final_fitted": final["fitted"], "final_fitted_uncertainty": final.get("fitted_uncertainty", rep["fitted_uncertainty"]),
        "power": power,
        # every run the loop used, stored before or run now, with its own wall time on one core
        "cost": ledger_cost(current_ledger()) | {"elapsed_s": time.perf_counter() - t_start,
                                                 "workers": "dask" if dask is not None else workers},
        "settings": {"points": points, "seeds": seeds, "check_seeds": check_seeds, "max_effects": max_effects,
                     "penalty": penalty, "alpha": alpha, "measurement_sd": list(measurement_sd),
                     "signature_seeds": n_sig},
    }
    (out_dir / "report.json").write_text(json.dumps(report, indent=1, default=float))
    (out_dir / "report.md").write_text(_markdown(report))
    _plots(report, base_rep, rep, groups, out_dir)
    return report


def _one_sided(ends: dict) -> dict:
    """name -> the settings run at one end only (``candidate_signatures``' ends)."""
    return {name: {s for s, e in per.items() if len(e) == 1} for name, per in ends.items()}


def _power(groups, J, signatures, st, n_sig, check_seeds, measurement_sd, trials, penalty, alpha,
           out_dir, log, one_sided=None) -> dict | None:
    """The detection-power estimate at the base fit (:mod:`.power`), with the seed spread the
    base structure test ``st`` used, or None (logged) when that spread is not known."""
    from .power import detection_power, write_power

    se = [st[nm]["seed_se"] for _, nm, _ in OUTPUTS]
    if not all(np.isfinite(se)):
        log("loop: no power estimate: the seed spread of a check value is not measured (one check seed and no "
            "signature runs at the fit to borrow it from)")
        return None
    log(f"loop: detection power, {trials} synthetic residuals per case (no new runs)")
    pw = detection_power(groups, J, signatures, se, measurement_sd, n_sig, check_seeds, trials=trials,
                         penalty=penalty, alpha=alpha, log=log, one_sided=one_sided)
    write_power(pw, out_dir)
    return pw


def refit_given_trials(rep: dict, cand) -> list[dict]:
    """The design points a refit with candidate ``cand`` takes over from the calibration
    ``rep``: its design trials and its fit, each with the candidate off (its ``off`` values,
    the settings' defaults).  Their runs are those the calibration made (its design runs,
    and its check runs for the seeds the design uses), so the store holds them."""
    off = {k: float(v) for k, v in cand.off.items() if k in cand.ranges}
    trials = [dict(t) for t in rep["design"]["trial_settings"]] + [dict(rep["fitted"])]
    return [t | off for t in trials]


def refit_points(points: int, n_settings: int, n_given: int) -> int:
    """New Sobol points of a refit that adds ``n_settings`` parameters: the base design's
    ``points`` plus 4 per added parameter, less the ``n_given`` points taken over, but at
    least 4 per added parameter (the given ones all lie on the face where the effect is off,
    so only the new ones resolve it)."""
    return max(4 * n_settings, points + 4 * n_settings - n_given)


def _bounds(c, s: str) -> tuple[float, float, bool]:
    lo, hi = c.ranges[s]
    return float(lo), float(hi), False


def _markdown(rep: dict) -> str:
    b, f = rep["base_error"], rep["final_error"]
    sp = rep["seed_spread_ci95"]
    L = ["# Residual analysis (shotcrete loop)", "", f"Verdict: **{rep['verdict']}**; effects added: "
         + (", ".join(rep["selected_effects"]) or "none")
         + (f" ({', '.join(rep['forced'])} as asked with --add, whatever the ranking said: see the table)"
            if rep.get("forced") else ""), "",
         "| | in-sample rebound [pp] | in-sample range [mm] | LOO rebound [pp] | LOO range [mm] |", "|---|---|---|---|---|",
         f"| base model | {b['in_sample']['rebound_pp']:.2f} | {b['in_sample']['range_mm']:.1f} | {b['loo']['rebound_pp']:.2f} | {b['loo']['range_mm']:.1f} |",
         f"| final model | {f['in_sample']['rebound_pp']:.2f} | {f['in_sample']['range_mm']:.1f} | {f['loo']['rebound_pp']:.2f} | {f['loo']['range_mm']:.1f} |",
         "", (f"Seed spread (mean 95 % CI half-width of a group's mean, from the "
              f"{rep.get('seed_spread_source') or 'check runs'}): rebound {sp['rebound_pp']:.2f} pp, "
              f"range {sp['range_mm']:.1f} mm; in-sample gain beyond it: rebound "
              f"{_yes_no(rep['gain_exceeds_seed_spread']['rebound_pp'])}, range "
              f"{_yes_no(rep['gain_exceeds_seed_spread']['range_mm'])}"
              if sp["rebound_pp"] is not None and sp["range_mm"] is not None else
              "Seed spread of a group's check mean: not measured (one check seed), so no gain can be said to "
              "exceed it; the structure test below borrows it from the signature's runs at the fit when they "
              "were run first (default), else is the F test alone"), "",
         "Scores in units of " + (rep["candidates"][0].get("score_units", "calibration (1 pp, 10 mm)")
                                  if rep["candidates"] else "-") + " per group and output.", "",
         "| step | candidate | LOO score | gain | penalised | p | amplitudes | helps |", "|---|---|---|---|---|---|---|---|"]
    for c in rep["candidates"]:
        amps = ", ".join(f"{k} {v:.2f}" for k, v in c["amplitudes"].items())
        L.append(f"| {c['step']} | {c['name']} | {c['loo_score']:.3f} | {c['gain']:.3f} | {c['penalised_gain']:.3f} | "
                 f"{c['p_value']:.3f} | {amps} | {c['helps']}{' (added as asked)' if c.get('forced') else ''} |")
    L += ["", "An amplitude is the multiple of a setting's signature that the ranking's fit takes: of its "
          "with - without at the value run, or, for a setting run at both ends of its range, of the change from "
          "the low end to the high end."]
    L += _signature_tables(rep)
    L += ["", "Structure of the residual at each step (F test on the factors, chi-square against the seed spread):", ""]
    for h in rep["history"]:
        s = h["structure"]
        L.append(f"- step {h['step']} ({h['added'] or 'base'}): rebound factor p {s['rebound_pp']['factor_p']:.3f}, "
                 f"chi2 p {s['rebound_pp']['chi2_p']:.3g}; range factor p {s['range_mm']['factor_p']:.3f}, "
                 f"chi2 p {s['range_mm']['chi2_p']:.3g}; beyond noise: {s['beyond_noise']} (sigma "
                 f"{s['rebound_pp']['sigma']:.2f} pp, {s['range_mm']['sigma']:.1f} mm, "
                 f"from the {s['rebound_pp'].get('seed_spread_source', 'check runs')} and the measurement sd)")
    L += ["", "Fitted: " + ", ".join(f"`{k}` = {v:.4g}" for k, v in rep["final_fitted"].items()), ""]
    if rep.get("cost"):
        c = rep["cost"]
        L += [f"Cost: {c['runs']} runs, {c['core_s']:.0f} core-seconds ({c['core_s'] / 3600:.2f} core-hours) "
              f"from the runs' own wall times; {c['runs_now']} of them ({c['core_s_now']:.0f} core-s) run by this "
              f"call, the rest taken from the store; this call took {c['elapsed_s']:.0f} s on "
              + (f"{c['workers']} local worker(s)" if c["workers"] != "dask" else "a Dask cluster") + ".", ""]
    return "\n".join(L)


def _yes_no(v) -> str:
    return "n/a" if v is None else ("yes" if v else "no")


def _signature_tables(rep: dict) -> list[str]:
    """Per group: the base residual and each ranked candidate's signature (with - without, same
    seeds), one table for the rebound [pp] and one for the range [mm]."""
    cols = [(c["step"], c["name"], s, e) for c in rep["candidates"] for s, d in c.get("signature", {}).items()
            for e in d.get("ends", [d])]
    if not cols:
        return []
    L = []
    for out, unit, fmt in (("rebound_pp", "pp", "{:+.2f}"), ("range_mm", "mm", "{:+.0f}")):
        L += ["", f"Signatures, {out.split('_')[0]} [{unit}]: the change of each group's output with the candidate at "
                  "the setting shown (against runs at the fit with the same seeds), beside the base residual "
                  "(measured - model):", "",
              "| group | design | residual | " + " | ".join(f"{n} {st}={d['value']:g}" + (f" (step {k})" if k > 1 else "")
                                                    for k, n, st, d in cols) + " |",
              "|---|---|---|" + "---|" * len(cols)]
        for g in rep["groups"]:
            k = str(g["group"])
            res = rep["base_residuals"][g["group"]][out]
            design = f"{g['aggregate_mm']:g} mm, {g['spray_distance_m']:g} m, {g['contraction_angle_deg']:g}°"
            L.append(f"| {k} | {design} | {fmt.format(res)} | "
                     + " | ".join(fmt.format(d["per_group"][k][out]) for *_, d in cols) + " |")
    return L


def _plots(rep: dict, base_rep: dict, final_rep: dict, groups: list[dict], out_dir: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    spread = rep.get("seed_spread_ci95") or {}

    def err(row, key, name):  # a group's own 95 % CI, else (one check seed) the pooled one-run spread
        h = row[key + "_ci95"]
        return h if np.isfinite(h) else (spread.get(name) or 0.0)

    fig, axes = plt.subplots(2, 3, figsize=(13, 7))
    for oi, (key, name, _) in enumerate(OUTPUTS):
        for fi, f in enumerate(FACTORS):
            ax = axes[oi, fi]
            for lab, r_ in (("base", base_rep), ("final", final_rep)):
                x = [g[f] for g in groups]
                y = [g[key] - row[key] for g, row in zip(groups, r_["groups"])]
                e = [err(row, key, name) for row in r_["groups"]]
                ax.errorbar(np.array(x) + (0.01 * np.ptp(x) if lab == "final" else 0), y, yerr=e, fmt="o",
                            capsize=2, label=f"{lab} model")
            ax.axhline(0, color="k", lw=0.8)
            ax.set_xlabel(f)
            ax.set_ylabel(f"residual {name} (measured - model)")
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"Residuals vs design factors; effects added: {', '.join(rep['selected_effects']) or 'none'} "
                 f"(verdict: {rep['verdict']}); bars: 95 % CI of the model value"
                 + (f" (from the {rep['seed_spread_source']})" if rep.get("seed_spread_source") else ""), fontsize=10)
    fig.tight_layout()
    fig.savefig(out_dir / "residuals.png", dpi=100)
    plt.close(fig)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    gi = np.arange(len(groups))
    for ax, (key, name, _) in zip(axes, OUTPUTS):
        ax.set_title(f"{name}: bars 95 % CI of the model value", fontsize=9)
        ax.bar(gi - 0.27, [g[key] for g in groups], 0.27, label="measured")
        for k, (lab, r_) in enumerate((("before", base_rep), ("after", final_rep))):
            ax.bar(gi + 0.27 * k, [row[key] for row in r_["groups"]], 0.27,
                   yerr=[err(row, key, name) for row in r_["groups"]],
                   capsize=2, label=f"model {lab}")
        ax.set_xticks(gi, [str(g["group"]) for g in groups])
        ax.set_xlabel("group")
        ax.set_ylabel(key)
        ax.grid(alpha=0.3, axis="y")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out_dir / "before_after.png", dpi=100)
    plt.close(fig)


# --------------------------------------------------------------------------- synthetic data
def synthesize(design: list[dict], base: SprayConfig, out_csv, effect: str | None = None, settings: dict | None = None,
               noise_pp: float = 0.0, noise_range_mm: float | None = None, seeds: int = 3, noise_seed: int = 12345,
               workers: int = 2, dask=None, arch: str = "cpu", log=print, store=None, fn=None,
               first_seed: int = 1001) -> list[dict]:
    """Simulated "measured" data in the field-data schema: every design point run with the
    effect's settings (``settings``; an effect name only checks they belong to it) over
    ``seeds`` seeds (``first_seed`` + k, k = 0.., not the calibration's), plus Gaussian noise (``noise_pp`` on the
    rebound, ``noise_range_mm`` on the range: 10 mm per pp unless given).  The file does not
    say which effect made it."""
    import csv

    from .candidates import CANDIDATES
    from ..batch.executor import run_spray

    fn = fn or run_spray
    settings = dict(settings or {})
    if effect not in (None, "none"):
        if effect not in CANDIDATES:
            from ..materials import did_you_mean

            raise SettingError("--effect", effect, "none or one of " + ", ".join(CANDIDATES), did_you_mean(effect, CANDIDATES))
        c = CANDIDATES[effect]
        own = set(c.ranges) | set(c.fixed)
        if not any(k in c.ranges for k in settings):
            raise SettingError("--set", settings, f"a value for one of {', '.join(c.ranges)} (the effect is off otherwise)")
        foreign = [k for k in settings if k not in own and k not in base.as_dict()]
        if foreign:
            raise SettingError("--set", foreign, "scene settings")
    if noise_pp < 0:
        raise SettingError("--noise", noise_pp, "a value >= 0 [pp]")
    noise_range_mm = 10.0 * noise_pp if noise_range_mm is None else noise_range_mm
    jobs = []
    for g in design:
        cfg = group_config(base, g).with_settings(settings)
        for s in range(first_seed, first_seed + seeds):
            jobs.append(Job(cfg.as_dict(), s, arch, tag={"phase": "synth", "group": g["group"]}))
    res = run_jobs(jobs, store or Path(out_csv).with_suffix(".runs"), workers=workers, dask=dask, log=log,
                   label="synthetic runs", fn=fn)
    rng = np.random.default_rng(noise_seed)
    rows = []
    for g in design:
        rr = [r for j, r in zip(jobs, res) if j.tag["group"] == g["group"]]
        rb = float(np.mean([r["rebound_pct"] for r in rr])) + rng.normal(0, noise_pp) if noise_pp else \
            float(np.mean([r["rebound_pct"] for r in rr]))
        sr = float(np.mean([r["spray_range_mm"] for r in rr])) + (rng.normal(0, noise_range_mm) if noise_range_mm else 0)
        rows.append({"group": g["group"], "aggregate_mm": g["aggregate_mm"], "spray_distance_m": g["spray_distance_m"],
                     "contraction_angle_deg": g["contraction_angle_deg"], "spray_range_mm": round(max(sr, 0.0), 3),
                     "rebound_pct": round(min(max(rb, 0.0), 100.0), 4)})
    Path(out_csv).parent.mkdir(parents=True, exist_ok=True)
    with open(out_csv, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["group", "aggregate_mm", "spray_distance_m", "contraction_angle_deg",
                                          "spray_range_mm", "rebound_pct"])
        w.writeheader()
        w.writerows(rows)
    return rows


DEFAULT_CASES = (
    ("none", {}),
    ("air_jet", {"air_jet_speed_m_s": 60.0}),
    ("cushion", {"cushion_wall_bond_scale": 0.2}),
    ("cushion", {"cushion_wall_bond_scale": 0.5}),
    ("rolling_resistance", {"rolling_friction": 0.3}),
    ("rolling_resistance", {"rolling_friction": 0.1}),
    ("itz", {"itz_bond_scale": 0.2}),
    ("itz", {"itz_bond_scale": 0.5}),
    ("bond_on_impact", {"bond_zone_fraction": 0.05}),
    ("bond_on_impact", {"bond_zone_fraction": 0.3}),
    ("angle_coupling", {"angle_speed_coeff_per_deg": 0.05}),
    ("angle_coupling", {"angle_divergence_coeff": 1.0}),
    ("angle_coupling", {"angle_divergence_coeff": 0.5}),
)


def synthetic_proof(groups: list[dict], base: SprayConfig, out_dir, params=DEFAULT_PARAMS, cases=DEFAULT_CASES,
                    points: int = 8, check_seeds: int = 2, signature_seeds: int = 1, synth_seeds=(1001, 1002),
                    noise_pp: float = 0.3, noise_draws: int = 3, penalty: float = 0.1, alpha: float = 0.05,
                    measurement_sd=None, workers: int = 2, dask=None, arch: str = "cpu", log=print,
                    store=None, fn=None) -> dict:
    """The confusion table of the residual analysis: synthetic data made by the simulator with
    a known effect (or none) at known strengths, traced by steps 2-4 of the loop.

    The base model is calibrated once to ``groups`` (the field data); every synthetic data
    set is then made at that fit with one case's settings, from one simulator seed of
    ``synth_seeds`` (packings the calibration never saw), plus ``noise_draws`` draws of
    Gaussian noise (``noise_pp`` on the rebound, 10 x that in mm on the range).  Each data
    set gets the structure test (its data's sd, ``measurement_sd`` = None: what it is by
    construction, one run's seed sd from the check runs and the added noise) and the
    ranking against the base fit's check runs, the
    candidates' signatures and the base parameters' sensitivities, all computed once (the
    calibration's design runs do not depend on the data).  What is left out: refitting the
    base parameters to each synthetic set (the ranking's J projection stands in for it), so
    this measures the tracing, not the recalibration.  Writes ``out_dir``/confusion.csv,
    confusion.md, confusion.png and proof.json; returns the report."""
    import csv

    from .candidates import CANDIDATES
    from ..batch.executor import run_spray

    fn = fn or run_spray
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    store = Path(store) if store else out_dir / "runs"
    common = dict(workers=workers, dask=dask, arch=arch, log=log, store=store, fn=fn)
    log("synthetic proof: base calibration")
    rep = calibrate(groups, base, out_dir / "base", params=list(params), points=points, seeds=1,
                    check_seeds=check_seeds, keep_surrogates=True, **common)
    fit_base = base.with_settings(rep["fitted"])
    signatures, ends = candidate_signatures(groups, base, rep["fitted"], CANDIDATES, signature_seeds, arch, store,
                                         workers=workers, dask=dask, log=log, fn=fn, first_seed=check_seeds + 1)
    one_sided = _one_sided(ends)
    J = surrogate_jacobian(rep["_surrogates"], groups, np.array(rep["_u_star"]))
    if measurement_sd is None:  # one simulator run per data set: its sd is one run's seed sd + the noise
        one = [pooled_seed_se(rep, k) * math.sqrt(check_seeds) for k, _, _ in OUTPUTS]
        measurement_sd = (math.hypot(one[0], noise_pp), math.hypot(one[1], 10 * noise_pp))
        log(f"synthetic proof: data sd {measurement_sd[0]:.2f} pp, {measurement_sd[1]:.1f} mm (one run + noise)")
    rng = np.random.default_rng(2026)
    trials = []
    for case, st in cases:
        for sd in synth_seeds:
            clean = synthesize(groups, fit_base, out_dir / "data" / f"{case}_{_label(st)}_seed{sd}.csv",
                               effect=case, settings=st, seeds=1, first_seed=sd, **common)
            for d in range(noise_draws):
                data = [dict(g) | {"rebound_pct": r["rebound_pct"] + rng.normal(0, noise_pp),
                                   "spray_range_mm": r["spray_range_mm"] + rng.normal(0, 10 * noise_pp)}
                        for g, r in zip(groups, clean)]
                st_res = structure(data, rep, measurement_sd)
                ranked = rank_candidates(data, rep["groups"], J, signatures, penalty=penalty, alpha=alpha, seed=d,
                                         sigma=[st_res[k]["sigma"] for _, k, _ in OUTPUTS],
                                         one_sided=one_sided)
                best = next((c["name"] for c in ranked if c["helps"]), None) if st_res["beyond_noise"] else None
                trials.append({"true": case, "settings": st, "strength": _label(st), "seed": sd, "noise_draw": d,
                               "beyond_noise": st_res["beyond_noise"], "selected": best or "none",
                               "scores": {c["name"]: {"penalised_gain": c["penalised_gain"], "p_value": c["p_value"]}
                                          for c in ranked}})
    names = ["none"] + list(CANDIDATES)
    rows = []
    for case, st in cases:
        sel = [t["selected"] for t in trials if t["true"] == case and t["settings"] == st]
        rows.append({"true": case, "strength": _label(st), "trials": len(sel)} | {n: sel.count(n) for n in names}
                    | {"correct_share": sel.count(case) / len(sel) if sel else float("nan")})
    with open(out_dir / "confusion.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    detected = {}
    for (case, _), row in zip(cases, rows):
        if case != "none" and row["correct_share"] >= 0.5:
            detected.setdefault(case, []).append(row["strength"])
    report = {"base_fitted": rep["fitted"], "measurement_sd": list(measurement_sd), "cases": [{"effect": c, "settings": st} for c, st in cases],
              "synth_seeds": list(synth_seeds), "noise_pp": noise_pp, "noise_draws": noise_draws, "confusion": rows,
              "detected_in_half_or_more": detected, "trials": trials,
              "left_out": "the base parameters are not refitted to each synthetic set (J projection instead)"}
    (out_dir / "proof.json").write_text(json.dumps(report, indent=1, default=float))
    lines = ["| true effect | strength | trials | " + " | ".join(names) + " | correct |",
             "|---|---|---|" + "---|" * len(names) + "---|"]
    for r in rows:
        lines.append(f"| {r['true']} | {r['strength']} | {r['trials']} | " + " | ".join(str(r[n]) for n in names)
                     + f" | {r['correct_share']:.0%} |")
    (out_dir / "confusion.md").write_text("\n".join(lines) + "\n")
    _confusion_plot(rows, names, out_dir / "confusion.png")
    return report


def _label(st: dict) -> str:
    return ",".join(f"{k}={v:g}" for k, v in st.items()) or "-"


def _confusion_plot(rows: list[dict], names: list[str], path, title: str | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    M = np.array([[r[n] / max(1, r["trials"]) for n in names] for r in rows])
    fig, ax = plt.subplots(figsize=(1.3 * len(names) + 3, 0.5 * len(rows) + 1.8))
    im = ax.imshow(M, cmap="Blues", vmin=0, vmax=1)
    for i, r in enumerate(rows):
        for j, n in enumerate(names):
            ax.text(j, i, str(r[n]), ha="center", va="center", color="white" if M[i, j] > 0.6 else "black")
    ax.set_xticks(range(len(names)), names, rotation=35, ha="right", rotation_mode="anchor")
    ax.set_yticks(range(len(rows)), [f"{r['true']} ({r['strength']})" for r in rows], fontsize=8)
    ax.set_xlabel("selected by the residual analysis")
    ax.set_ylabel("effect in the synthetic data")
    fig.colorbar(im, ax=ax, label="share of trials")
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


__all__ = ["candidate_signatures", "rank_candidates", "run_loop", "structure", "synthesize", "synthetic_proof"]
