"""Candidate effects' signatures and their ranking out of sample (steps 3 and 4 of the loop,
:mod:`.loop`): the runs with and without each candidate at the base fit, and the
leave-one-group-out score, gain, penalty and permutation p value of each."""

from __future__ import annotations

import itertools

import numpy as np

from ..batch.executor import Job, run_jobs
from ..batch.field import fitted_config
from ..shotcrete.settings import SprayConfig
from .residual import _stack, rank_units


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


def _loo(r: np.ndarray, A: np.ndarray, n: int, nonneg=(), box=None) -> tuple[float, np.ndarray]:
    """Leave-one-group-out fit of r ~ A x (both outputs of a group left out together; x[k] >=
    0 for k in ``nonneg``, or lo <= x <= hi with ``box`` = (lo, hi) arrays: exact bounded least
    squares); returns the weighted MAE and the per-group, per-output absolute errors."""
    err = np.zeros((n, 2))
    for k in range(n):
        test = np.array([k, k + n])
        train = np.setdiff1d(np.arange(2 * n), test)
        if not A.shape[1]:
            pred = np.zeros(2)
        elif box is not None:
            pred = A[test] @ _box_fit(A[train], r[train], box)
        else:
            x = _fit(A[train], r[train], nonneg)
            pred = A[test] @ x
        err[k] = np.abs(r[test] - pred)
    return float(err.mean()), err


def _box_fit(A: np.ndarray, r: np.ndarray, box) -> np.ndarray:
    """Least squares r ~ A x with box[0] <= x <= box[1], exact: the unconstrained solution where it
    is within the bounds, else the best feasible one of every combination of the bounded columns
    free or at a bound, the others refitted (one vector: ``compare._solve`` does many at once)."""
    lo, hi = box
    x = np.linalg.lstsq(A, r, rcond=None)[0]
    if np.all(x >= lo) and np.all(x <= hi):
        return x
    nb = [j for j in range(A.shape[1]) if np.isfinite(lo[j]) or np.isfinite(hi[j])]
    best, out = np.inf, None
    for combo in itertools.product(*[[None, lo[j], hi[j]] for j in nb]):
        fixed = {j: v for j, v in zip(nb, combo) if v is not None and np.isfinite(v)}
        if len(fixed) < sum(v is not None for v in combo):
            continue  # an infinite bound
        y = np.zeros(A.shape[1])
        for j, v in fixed.items():
            y[j] = v
        rest = [k for k in range(A.shape[1]) if k not in fixed]
        res = r - A @ y
        if rest:
            y[rest] = np.linalg.lstsq(A[:, rest], res, rcond=None)[0]
        if np.any(y < lo - 1e-9) or np.any(y > hi + 1e-9):
            continue
        obj = float(((r - A @ y) ** 2).sum())
        if obj < best - 1e-12 * (1 + best if np.isfinite(best) else 1):
            best, out = obj, y
    return out


def _box(d: int, settings, bounds: dict | None):
    """(lo, hi) of [J dp, amplitudes]: dp free, each amplitude within ``bounds`` (setting ->
    (lo, hi)); None without bounds."""
    if not bounds:
        return None
    lo = np.concatenate([np.full(d, -np.inf), [bounds.get(s, (-np.inf, np.inf))[0] for s in settings]])
    hi = np.concatenate([np.full(d, np.inf), [bounds.get(s, (-np.inf, np.inf))[1] for s in settings]])
    return lo, hi


def rank_candidates(
    groups: list[dict],
    base_rows: list[dict],
    J: np.ndarray,
    signatures: dict,
    penalty: float = 0.1,
    alpha: float = 0.05,
    permutations: int = 400,
    seed: int = 0,
    sigma=None,
    one_sided: dict | None = None,
    bounds: dict | None = None,
) -> list[dict]:
    """Score every candidate (see the module docstring, step 4).  ``signatures``: name ->
    {setting: array (groups, 2)}; ``J``: array (2 groups, base parameters); ``sigma``: the
    noise sd of a residual, rebound pp and range mm (the units of ``rank_units``);
    ``one_sided``: name -> the settings whose "off" is an end of their range, whose amplitude
    is held >= 0 (a negative one is an effect the candidate cannot make: a negative rolling
    friction or air speed); ``bounds``: name -> {setting: (lo, hi)}, the plausible range of each
    amplitude in units of its signature (``compare.amplitude_bounds``; replaces ``one_sided``
    for that candidate: exact bounded least squares)."""
    n = len(groups)
    w, units = rank_units(sigma)
    wv = np.ones(2 * n) if w is None else np.repeat(w, n)
    r = wv * _stack(
        np.array(
            [
                [g["rebound_pct"] - b["rebound_pct"], g["spray_range_mm"] - b["spray_range_mm"]]
                for g, b in zip(groups, base_rows)
            ]
        )
    )
    J = J * wv[:, None]
    base_score, _ = _loo(r, J, n)
    out = []
    for name, sig in signatures.items():
        rng = np.random.default_rng(seed)  # the same permutations for every candidate: its p is its own
        S = np.column_stack([wv * _stack(np.asarray(s)) for s in sig.values()])
        A = np.column_stack([J, S])
        nonneg = [J.shape[1] + i for i, st in enumerate(sig) if st in (one_sided or {}).get(name, ())]
        box = _box(J.shape[1], list(sig), (bounds or {}).get(name))
        score, err = _loo(r, A, n, nonneg, box)
        x = _fit(A, r, nonneg) if box is None else _box_fit(A, r, box)
        gain = base_score - score
        pen = penalty * base_score * S.shape[1]
        count = 0
        for _ in range(permutations):
            perm = rng.permutation(n)
            Sp = np.concatenate([S[:n][perm], S[n:][perm]])
            sp, _ = _loo(r, np.column_stack([J, Sp]), n, nonneg, box)
            count += (base_score - sp) >= gain
        p = (count + 1) / (permutations + 1)
        amps = {s: float(a) for s, a in zip(sig, x[J.shape[1] :])}
        out.append(
            {
                "name": name,
                "loo_score": score,
                "base_loo_score": base_score,
                "gain": gain,
                "penalty": pen,
                "penalised_gain": gain - pen,
                "p_value": float(p),
                "amplitudes": amps,
                "score_units": units,
                "helps": bool(gain - pen > 0 and p < alpha),
            }
        )
    out.sort(key=lambda c: -c["penalised_gain"])
    return out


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


def signature_jobs(
    groups: list[dict],
    base: SprayConfig,
    fitted: dict,
    candidates: dict,
    n_sig: int,
    arch: str,
    first_seed: int = 1,
) -> tuple[list[Job], list[tuple], list[Job], dict]:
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
                        sig_jobs.append(
                            Job(
                                fitted_cfgs[g["group"]].with_settings({s: v}).as_dict(),
                                sd,
                                arch,
                                tag={"phase": "signature", "effect": name, "setting": s, "group": g["group"]},
                            )
                        )
                        sig_index.append((name, s, v, g["group"]))
    pjobs = [
        Job(fitted_cfgs[g["group"]].as_dict(), sd, arch, tag={"phase": "signature-off", "group": g["group"]})
        for g in groups
        for sd in range(first_seed, first_seed + n_sig)
    ]
    return sig_jobs, sig_index, pjobs, sig_values


def candidate_signatures(
    groups: list[dict],
    base: SprayConfig,
    fitted: dict,
    candidates: dict,
    n_sig: int,
    arch: str,
    store,
    workers: int = 2,
    dask=None,
    log=print,
    fn=None,
    first_seed: int = 1,
) -> tuple[dict, dict]:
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
    from ..shotcrete.job import run_spray

    fn = fn or run_spray
    sig_jobs, sig_index, pjobs, sig_values = signature_jobs(
        groups, base, fitted, candidates, n_sig, arch, first_seed
    )
    # one batch, so that no worker waits for the slowest run of a first half
    res = run_jobs(
        sig_jobs + pjobs,
        store,
        workers=workers,
        dask=dask,
        log=log,
        label="signature runs (with and without the effect)",
        fn=fn,
    )
    sres, pres = res[: len(sig_jobs)], res[len(sig_jobs) :]
    paired = {}
    for g in groups:
        rr = [r for j, r in zip(pjobs, pres) if j.tag["group"] == g["group"]]
        paired[g["group"]] = (
            np.mean([x["rebound_pct"] for x in rr]),
            np.mean([x["spray_range_mm"] for x in rr]),
        )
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
                    arr.append(
                        [
                            np.mean([x["rebound_pct"] for x in rr]) - b0[0],
                            np.mean([x["spray_range_mm"] for x in rr]) - b0[1],
                        ]
                    )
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


def signature_entries(groups: list[dict], per_setting: dict) -> dict:
    """A candidate's signatures for ``report.json``: setting -> the end farthest from off (its
    value and per-group values; the keys from before both ends were run), ``ends`` (every end
    run) and ``ranked_on``.  ``per_setting``: setting -> {value: (groups, 2) with - without}."""
    out = {}
    for s, per_end in per_setting.items():
        ends = [{"value": float(v), "per_group": _per_group(groups, a)} for v, a in per_end.items()]
        out[s] = ends[0] | {
            "ends": ends,
            "ranked_on": (
                "with - without at the value"
                if len(ends) == 1
                else f"the change from {min(per_end):g} to {max(per_end):g} (both ends)"
            ),
        }
    return out


def _one_sided(ends: dict) -> dict:
    """name -> the settings run at one end only (``candidate_signatures``' ends)."""
    return {name: {s for s, e in per.items() if len(e) == 1} for name, per in ends.items()}


def _bounds(c, s: str) -> tuple[float, float, bool]:
    lo, hi = c.ranges[s]
    return float(lo), float(hi), False
