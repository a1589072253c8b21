"""The residual of a calibrated model against measured data, and whether it holds structure beyond
noise (step 2 of the loop, :mod:`.loop`): residual per group and output, the seed spread of the
model's mean, the re-tunable part projected out, F and chi-square tests; the units residuals are
ranked in."""

from __future__ import annotations

import math

import numpy as np

from ..batch.executor import Job, stored_result
from ..batch.field import fitted_config
from ..shotcrete.settings import SprayConfig
from .surrogate import RANGE_SCALE_MM, REBOUND_SCALE_PP

OUTPUTS = (("rebound_pct", "rebound_pp", REBOUND_SCALE_PP), ("spray_range_mm", "range_mm", RANGE_SCALE_MM))


FACTORS = ("aggregate_mm", "spray_distance_m", "contraction_angle_deg")


def _errors(rep: dict) -> dict:
    return {
        "in_sample": {
            "rebound_pp": rep["in_sample_mae_rebound_pp"],
            "range_mm": rep["in_sample_mae_range_mm"],
        },
        "loo": {"rebound_pp": rep["loo_mae_rebound_pp"], "range_mm": rep["loo_mae_range_mm"]},
    }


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


def replicate_seed_se(
    groups: list[dict], base: SprayConfig, rep: dict, n_sig: int, arch: str, store
) -> list | None:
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


def structure(
    groups: list[dict], rep: dict, measurement_sd=MEASUREMENT_SD, seed_se=None, J=None, noise=None
) -> dict:
    """Is there structure in the residuals beyond noise?

    The residual r (measured - model, per group and output) is first cleared of what
    re-tuning the fitted parameters could still remove (its least-squares projection on
    their sensitivities J, each output weighted by 1 / sigma when sigma is known), leaving
    r_perp.  Then per output: an F test of r_perp on the three design factors, and a chi-square of r_perp /
    sigma with n - d/2 degrees of
    freedom, sigma^2 = (standard error of the model's mean over seeds, pooled over the
    groups)^2 + (``measurement_sd``)^2.  The data do not carry their own scatter, so the
    measurement's sd is an assumption (default 0.3 pp and 3 mm for a mean of 10 field
    tests; ``--measurement-sd``).  Beyond noise: F p < 0.05 or chi-square p < 0.01 for
    either output (the F test alone with one check seed, whose spread is not measured,
    unless ``seed_se`` gives it: the standard errors, rebound pp and range mm, of the check
    mean from replicates elsewhere, ``replicate_seed_se``).  ``J``: the sensitivities, when
    already computed (else from ``rep``'s surrogates, if it kept them).  ``noise``: the
    comparison's noise (``noise.fit_noise``, when ``usable``): then each group's residual is
    weighed by its own sigma (its aggregate class's robust seed sd with the measurement sd),
    in the projection and the chi-square, instead of one pooled figure for all groups, which
    one wild pair of runs can set (``sigma`` reports their root mean square)."""
    from scipy import stats

    n = len(groups)
    r = np.array([[g[k] - row[k] for k, _, _ in OUTPUTS] for g, row in zip(groups, rep["groups"])])
    se_used = [
        float(seed_se[oi]) if seed_se is not None else pooled_seed_se(rep, key)
        for oi, (key, _, _) in enumerate(OUTPUTS)
    ]
    sig = [math.hypot(e, measurement_sd[oi]) for oi, e in enumerate(se_used)]
    sig_g = np.tile(sig, (n, 1))  # (groups, 2): one figure for every group ...
    source = "check runs" if seed_se is None else BORROWED_SOURCE
    if noise is not None and noise.get("usable"):  # ... or each group's own
        sig_g = np.asarray(noise["sigma"], dtype=float)
        sig = list(np.sqrt((sig_g**2).mean(axis=0)))
        se_used = list(np.sqrt(np.maximum((sig_g**2 - np.asarray(measurement_sd) ** 2).mean(axis=0), 0.0)))
        source = noise["source"]
    rs = _stack(r)
    d = 0
    if J is None and "_surrogates" in rep:
        J = surrogate_jacobian(rep["_surrogates"], groups, np.array(rep["_u_star"]))
    if J is not None:
        d = J.shape[1]
        # weighted by 1 / sigma of each output where the spread is known (generalised least squares): with the
        # calibration's weights the projection fitted the noisier output and moved the other's residual, and
        # pure
        # noise came out beyond noise in 41 % of trials at the default preset (rebound chi-square; power.py)
        ok = np.all(np.isfinite(sig_g)) and np.min(sig_g) > 0
        wv = np.ones(2 * n)
        if ok:
            wv = np.concatenate([REBOUND_SCALE_PP / sig_g[:, 0], RANGE_SCALE_MM / sig_g[:, 1]])
        x, *_ = np.linalg.lstsq(J * wv[:, None], rs * wv, rcond=None)
        rs = rs - J @ x
    r_perp = np.column_stack([rs[:n] * REBOUND_SCALE_PP, rs[n:] * RANGE_SCALE_MM])
    out = {"projected_out_parameters": d}
    for oi, (_key, name, _) in enumerate(OUTPUTS):
        rr = r_perp[:, oi]
        se = sig_g[:, oi]
        res = {
            "sigma": float(sig[oi]),
            "sigma_per_group": se.tolist(),
            "seed_se": float(se_used[oi]),
            "seed_spread_measured": bool(np.all(np.isfinite(se))),
            "seed_spread_source": source,
            "residual": r[:, oi].tolist(),
            "residual_after_retuning": rr.tolist(),
            "mean": float(r[:, oi].mean()),
            "mae": float(np.abs(r[:, oi]).mean()),
        }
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
        res["beyond_noise"] = bool(
            res["factor_p"] < 0.05 or (np.isfinite(res["chi2_p"]) and res["chi2_p"] < 0.01)
        )
        out[name] = res
    out["beyond_noise"] = any(out[nm]["beyond_noise"] for _, nm, _ in OUTPUTS)
    return out


def _stack(per_group: np.ndarray) -> np.ndarray:
    """(groups, 2 outputs) -> weighted vector (rebound / 1 pp, range / 10 mm)."""
    return np.concatenate([per_group[:, 0] / REBOUND_SCALE_PP, per_group[:, 1] / RANGE_SCALE_MM])


def rank_units(sigma) -> tuple[np.ndarray | None, str]:
    """The ranking's units per output: (weights on the calibration's stacked units, or None for
    those, and their name).  With ``sigma`` (rebound pp, range mm) finite and > 0, each output
    in units of its own sigma, so that each counts by its precision (the structure test's
    weighting); else the calibration's 1 pp and 10 mm."""
    if sigma is not None and all(np.isfinite(sigma)) and min(sigma) > 0:
        return np.array(
            [REBOUND_SCALE_PP / sigma[0], RANGE_SCALE_MM / sigma[1]]
        ), f"sigma ({sigma[0]:.2f} pp, {sigma[1]:.1f} mm)"
    return None, f"calibration ({REBOUND_SCALE_PP:g} pp, {RANGE_SCALE_MM:g} mm)"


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
