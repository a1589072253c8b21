"""The noise sd of a residual, per group and output, with where it came from (issue 28, item 2;
``../shared/LOOP-AUDIT.md`` finding 7, "the noise is two runs").

A residual r = measured - (mean of the C check runs at the fit) has variance
sigma_seed^2 / C + sigma_meas^2: the seed spread of one run at the fit, and the measurement's sd
(``--measurement-sd``, an assumption: the data carry no scatter of their own).

Before, sigma_seed was the root mean square of the per-group sample variances of the runs at the
fit, one pooled figure for all groups.  With one check seed and one signature seed that is 8
pairs, and one pair can carry almost all of it: at the default preset group 4's pair (0.36 vs
7.54 % rebound) made about 99 % of the pooled variance.  The 15 mm groups do scatter more than
the 5 mm ones (larger stones, fewer of them), so one figure for all is wrong for both.

Here sigma_seed is estimated **per aggregate class** (the groups with the same ``aggregate_mm``,
which share their packing's coarseness), from **every stored run at the fit** of every group of
the class (check seeds 1..C and the signature's reference seeds after them), robustly: every
difference of two runs of the same group, over sqrt(2), is N(0, sigma_seed^2) whatever the group's
mean, and sigma_seed = median |difference / sqrt(2)| / 0.6745 (the normal's median absolute value;
the pairwise form of Rousseeuw and Croux's Sn / Qn idea, which a wild run enters only through its
own pairs).  One wild pair moves a median of four pairs little; it moved the mean of their
variances by a factor of 20.  The classical pooled sd of the class is reported beside it.  A floor
of a tenth of the classical figure keeps a class whose median run pair is identical from having no
seed noise at all.  A class with no group of two or more runs takes the estimate of all groups
together (said in ``source``)."""

from __future__ import annotations

import itertools
import math

import numpy as np

from ..batch.executor import Job, stored_result
from ..batch.field import fitted_config
from .residual import FACTORS, OUTPUTS

MAD_NORMAL = 0.6744897501960817  # median of |Z|, Z standard normal
FLOOR_SHARE = 0.1  # the robust sd is at least this share of the classical pooled sd of its class
CLASS_KEY = "aggregate_mm"


def _deviations(runs: list[np.ndarray]) -> np.ndarray:
    """(m, 2): every within-group difference of two runs / sqrt(2), each N(0, sd^2) of one run,
    over the groups of two or more runs."""
    out = [
        (x[i] - x[j]) / math.sqrt(2.0)
        for x in (np.asarray(r, dtype=float) for r in runs)
        for i, j in itertools.combinations(range(len(x)), 2)
    ]
    return np.array(out, dtype=float).reshape(-1, 2)


def _classical(runs: list[np.ndarray]) -> np.ndarray:
    """(2,): the pooled sample sd sqrt(sum (k - 1) s^2 / sum (k - 1)) of the groups of 2+ runs."""
    rr = [np.asarray(r, float) for r in runs if len(r) >= 2]
    if not rr:
        return np.full(2, np.nan)
    ss = sum(((x - x.mean(axis=0)) ** 2).sum(axis=0) for x in rr)
    return np.sqrt(ss / sum(len(x) - 1 for x in rr))


def robust_sd(runs: list[np.ndarray]) -> np.ndarray:
    """(2,) rebound pp, range mm: the robust seed sd of one run from ``runs`` (a list of (k, 2)
    arrays, one per group, that share their noise), with the floor of the module docstring; NaN
    without a group of two runs."""
    e = _deviations(runs)
    if not len(e):
        return np.full(2, np.nan)
    mad = np.median(np.abs(e), axis=0) / MAD_NORMAL
    return np.maximum(mad, FLOOR_SHARE * _classical(runs))


def class_noise(groups: list[dict], runs: dict, check_seeds, measurement_sd) -> dict:
    """sigma per group and output (module docstring) from ``runs``: group -> (k, 2) array of the
    runs at the fit (rebound pct, range mm), k >= 0.  ``check_seeds``: the runs a group's check
    value is the mean of, one count for all groups or group -> count (the discriminating runs
    give some groups more).  Returns a JSON-ready dict: ``sigma`` (groups, 2), ``per_group``
    (group -> sigma, seed sd, class, runs, check runs, source), ``classes`` (class -> robust and
    classical seed sd, groups, runs, degrees of freedom), ``measurement_sd``, ``check_seeds``,
    ``method``."""
    per = check_seeds if isinstance(check_seeds, dict) else {g["group"]: check_seeds for g in groups}
    Cg = {gid: max(1, int(c)) for gid, c in per.items()}
    msd = np.asarray(measurement_sd, dtype=float)
    every = [runs.get(g["group"], np.zeros((0, 2))) for g in groups]
    overall = robust_sd(every)
    classes: dict = {}
    for g, r in zip(groups, every):
        classes.setdefault(g[CLASS_KEY], []).append((g["group"], r))
    cls_out, per_group, sigma = {}, {}, []
    for c, members in classes.items():
        rr = [r for _, r in members]
        sd = robust_sd(rr)
        source = f"the {c:g} mm class"
        if not np.all(np.isfinite(sd)):
            sd, source = overall, "all groups (no replicate runs in the class)"
        cls_out[f"{c:g}"] = {
            "seed_sd": {"rebound_pp": float(sd[0]), "range_mm": float(sd[1])},
            "classical_seed_sd": dict(zip(("rebound_pp", "range_mm"), map(float, _classical(rr)))),
            "groups": [gid for gid, _ in members],
            "runs": int(sum(len(r) for r in rr)),
            "dof": int(sum(len(r) - 1 for r in rr if len(r) >= 2)),
            "source": source,
        }
        for gid, r in members:
            s = np.sqrt(sd**2 / Cg[gid] + msd**2)
            per_group[str(gid)] = {
                "sigma": {"rebound_pp": float(s[0]), "range_mm": float(s[1])},
                "seed_sd": {"rebound_pp": float(sd[0]), "range_mm": float(sd[1])},
                "class": f"{c:g}",
                "runs": int(len(r)),
                "check_runs": Cg[gid],
                "source": source,
            }
    sigma = [[per_group[str(g["group"])]["sigma"][k] for _, k, _ in OUTPUTS] for g in groups]
    return {
        "sigma": sigma,
        "per_group": per_group,
        "classes": cls_out,
        "measurement_sd": msd.tolist(),
        "check_seeds": Cg[groups[0]["group"]]
        if len(set(Cg.values())) == 1
        else {str(k): v for k, v in Cg.items()},
        "method": (
            "sigma^2 = seed_sd^2 / check_seeds + measurement_sd^2; seed_sd per aggregate class, the median "
            "absolute within-group difference of two stored runs at the fit / (sqrt(2) 0.6745), "
            f"at least {FLOOR_SHARE:g} x the class's pooled sd"
        ),
    }


def runs_at_fit(groups: list[dict], base, fitted: dict, seeds: int, arch: str, store) -> dict:
    """group -> (k, 2) array of the stored runs at ``fitted`` with seeds 1..``seeds`` (the check
    runs and the signature's reference runs; those not in ``store`` are left out)."""
    out = {}
    for g in groups:
        cfg = fitted_config(base, g, fitted).as_dict()
        vals = [stored_result(store, Job(cfg, sd, arch)) for sd in range(1, seeds + 1)]
        x = [[v[k] for k, _, _ in OUTPUTS] for v in vals if v is not None]
        x = np.array([row for row in x if np.all(np.isfinite(row))], dtype=float).reshape(-1, 2)
        out[g["group"]] = x
    return out


def fit_noise(groups, base, fitted, check_seeds, n_sig, measurement_sd, arch, store) -> dict:
    """``class_noise`` of the stored runs at ``fitted`` (check seeds 1..C and reference seeds
    C+1..C+``n_sig``), with ``usable`` (every sigma finite and > 0) and ``source``."""
    runs = runs_at_fit(groups, base, fitted, check_seeds + n_sig, arch, store)
    noise = class_noise(groups, runs, check_seeds, measurement_sd)
    s = np.asarray(noise["sigma"], dtype=float)
    noise["usable"] = bool(np.all(np.isfinite(s)) and np.min(s) > 0)
    noise["source"] = "per aggregate class, every run at the fit"
    return noise


def noise_table(noise: dict) -> list[str]:
    """report.md lines: sigma per group, its class and runs."""
    L = [
        "",
        "Noise of the comparison per group (" + noise["method"] + f"; measurement sd "
        f"{noise['measurement_sd'][0]:g} pp, {noise['measurement_sd'][1]:g} mm):",
        "",
        "| group (class) | runs at the fit | seed sd [pp] | seed sd [mm] | sigma [pp] | sigma [mm] |",
        "|---|---|---|---|---|---|",
    ]
    for gid, p in noise["per_group"].items():
        sd, sg = p["seed_sd"], p["sigma"]
        L.append(
            f"| {gid} ({p['class']} mm) | {p['runs']} | {sd['rebound_pp']:.3f} | {sd['range_mm']:.2f} | "
            f"{sg['rebound_pp']:.3f} | {sg['range_mm']:.2f} |"
        )
    L += ["", "| class [mm] | runs | dof | robust seed sd [pp, mm] | classical pooled sd [pp, mm] |"]
    L += ["|---|---|---|---|---|"]
    for c, v in noise["classes"].items():
        r, k = v["seed_sd"], v["classical_seed_sd"]
        L.append(
            f"| {c} | {v['runs']} | {v['dof']} | {r['rebound_pp']:.3f}, {r['range_mm']:.2f} | "
            f"{k['rebound_pp']:.3f}, {k['range_mm']:.2f} |"
        )
    return L


def interaction_sd(groups: list[dict]) -> dict:
    """The measurement sd estimated from the data themselves (``--measurement-sd interactions``),
    on a full two-level factorial in the design factors (every combination of each factor's two
    levels once: the field's 2^3): each interaction contrast c = sum(x y) / sqrt(n), x the product
    of the +-1 codes of two or more factors, is N(0, sd^2) when the true interactions are zero, so
    sd^2 = mean c^2 over the interactions (4 of the 2^3's 7 contrasts), with k degrees of freedom
    and the chi-square 95 % interval.  An upper bound of the noise where real interactions exist
    (``../shared/LOOP-AUDIT.md`` 2.4: 0.60 pp, 9.9 mm on the field data).  Refused, naming the
    option, on any other design."""
    from scipy import stats

    from ..errors import SettingError

    F = np.array([[float(g[f]) for f in FACTORS] for g in groups])
    lo, hi = F.min(axis=0), F.max(axis=0)
    two = np.all((F == lo) | (F == hi)) and np.all(hi > lo)
    X = np.where(F == hi, 1.0, -1.0)
    full = two and len({tuple(x) for x in X}) == len(groups) == 2 ** len(FACTORS)
    if not full:
        raise SettingError(
            "--measurement-sd",
            "interactions",
            f"a design that is a full two-level factorial in {', '.join(FACTORS)} "
            f"({2 ** len(FACTORS)} groups, each combination once); else PP,MM",
        )
    n = len(groups)
    C = [
        np.prod(X[:, list(c)], axis=1)
        for k in range(2, len(FACTORS) + 1)
        for c in itertools.combinations(range(len(FACTORS)), k)
    ]
    out = {"method": "interaction contrasts of the two-level factorial (true interactions taken as zero)"}
    dof = len(C)
    for key, name, _ in OUTPUTS:
        y = np.array([float(g[key]) for g in groups])
        c = np.array([x @ y / math.sqrt(n) for x in C])
        sd = float(math.sqrt((c**2).mean()))
        ci = [float(sd * math.sqrt(dof / stats.chi2.ppf(q, dof))) for q in (0.975, 0.025)]
        out[name] = {"sd": sd, "ci95": ci, "contrasts": c.tolist()}
    out["dof"] = dof
    return out


__all__ = ["class_noise", "fit_noise", "interaction_sd", "noise_table", "robust_sd", "runs_at_fit"]
