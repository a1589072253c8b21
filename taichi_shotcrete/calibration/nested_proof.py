"""The synthetic proof of the nested comparison (:mod:`.compare`) without the simulator: residuals
in closed form on a design (the field's 8 groups by default), r = truth + Gaussian noise at the
comparison's sigma, for

* ``noise``: no discrepancy at all;
* ``offset``: a constant per output (the shape of the field's residual);
* ``discrepancy``: the offset plus a pattern that no candidate and no null-model column can make
  (a fixed pattern with its projection on all of them taken out);
* each candidate at one or more strengths (a share of its strongest plausible amplitude), on top
  of the offset.

Traced right: nothing accepted for the first three, the planted candidate for the others.  Each
share comes with its 95 % Wilson interval.  Every data set of a case is scored at once
(``Comparison.evaluate`` is vectorised), so hundreds of data sets take seconds."""

from __future__ import annotations

import math

import numpy as np

from .compare import Comparison


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a share k / n."""
    if n == 0:
        return (float("nan"), float("nan"))
    p = k / n
    c = z * z / n
    mid = (p + c / 2) / (1 + c)
    half = z * math.sqrt(p * (1 - p) / n + c / (4 * n)) / (1 + c)
    # exact at the ends (rounding left the upper bound of n / n at 1 - 1e-16, below the share)
    return (0.0 if k == 0 else max(0.0, mid - half), 1.0 if k == n else min(1.0, mid + half))


def strongest(bounds: dict) -> dict:
    """Setting -> the bound of its amplitude farthest from 0 (the strongest plausible effect)."""
    return {s: (hi if abs(hi) >= abs(lo) else lo) for s, (lo, hi) in bounds.items()}


def foreign_pattern(cmp: Comparison, size: float = 3.0, seed: int = 7) -> np.ndarray:
    """(groups, 2) pp and mm: a pattern outside the span of every model's columns (so no
    candidate and no discrepancy of the null can make it), scaled so that its largest value is
    ``size`` sigma."""
    n = cmp.n
    A = np.column_stack([m[0] for m in cmp.models.values()])
    v = np.random.default_rng(seed).normal(size=2 * n)
    Q, sv, _ = np.linalg.svd(A, full_matrices=False)
    Q = Q[:, sv > 1e-9 * sv.max()]
    v = v - Q @ (Q.T @ v)
    if np.abs(v).max() < 1e-9:
        raise ValueError("the models' columns span every pattern on this design: no foreign discrepancy")
    v *= size / np.abs(v).max()
    return np.column_stack([v[:n], v[n:]]) / cmp.w.reshape(2, n).T


def nested_proof(
    factors,
    sigma,
    signatures: dict,
    bounds: dict,
    J=None,
    null: str = "offset",
    datasets: int = 200,
    planted_datasets: int | None = None,
    permutations: int = 199,
    strengths=(1.0,),
    offset=(5.0, 50.0),
    trend=None,
    alpha: float = 0.05,
    seed: int = 0,
    scheme: str = "both",
) -> dict:
    """The proof of the module docstring: ``datasets`` residuals per case (``planted_datasets`` for
    the cases with a candidate planted, where given), each traced by the
    comparison; ``offset`` (pp, mm) is the discrepancy of every case but pure noise; ``trend``:
    (factors, 2) slopes (pp, mm per half-range of each factor) of an extra case "trend", the
    offset plus main effects of the factors that no candidate was made from.  Returns
    {"rows": one per case (true, strength, datasets, counts of each effect accepted, right,
    share_right, share_right_ci95, false_effect_share where nothing was planted), "sigma", ...}."""
    cmp = Comparison(factors, sigma, J, signatures, bounds, null)
    n = cmp.n
    off = np.tile(np.asarray(offset, dtype=float), (n, 1))
    cases = [
        ("noise", None, np.zeros((n, 2))),
        ("offset", None, off),
        ("discrepancy", None, off + foreign_pattern(cmp)),
    ]
    if trend is not None:  # the offset plus main effects of the factors: a generic discrepancy
        F = np.asarray(factors, dtype=float)
        Fc = (F - F.mean(axis=0)) / np.where(np.ptp(F, axis=0) > 0, np.ptp(F, axis=0) / 2, 1.0)
        cases.append(("trend", None, off + Fc @ np.asarray(trend, dtype=float)))
    for name, sig in signatures.items():
        top = strongest(bounds[name])
        for f in strengths:
            truth = off + sum(f * top[s] * np.asarray(v, dtype=float) for s, v in sig.items())
            cases.append((name, f, truth))
    rng = np.random.default_rng(seed)
    rows = []
    for ci, (name, f, truth) in enumerate(cases):
        nd = datasets if f is None or planted_datasets is None else planted_datasets
        r = truth[None] + rng.normal(size=(nd, n, 2)) * cmp.sigma[None]
        ev = cmp.evaluate(cmp.units(r), permutations, seed + ci, alpha, scheme=scheme)
        got = [cmp.models[cmp.family[c]][3] if a else None for c, a in zip(ev["choice"], ev["accepted"])]
        want = name if f is not None else None
        right = sum(g == want for g in got)
        row = {
            "true": name,
            "strength": f,
            "datasets": nd,
            "accepted": {c: got.count(c) for c in cmp.candidates},
            "right": right,
            "share_right": right / nd,
            "share_right_ci95": wilson(right, nd),
            "nested_gain_mean": float(ev["nested_gain"].mean()),
        }
        if f is None:
            wrong = nd - right
            row["false_effect_share"] = wrong / nd
            row["false_effect_ci95"] = wilson(wrong, nd)
        rows.append(row)
    return {
        "rows": rows,
        "sigma": cmp.sigma[0].tolist(),
        "null_model": cmp.null,
        "permutations": permutations,
        "offset": list(offset),
    }


def proof_table(rep: dict) -> str:
    """The proof as a markdown table."""
    lines = [
        "| true | strength | data sets | traced right | 95 % interval | false effect |",
        "|---|---|---|---|---|---|",
    ]
    for r in rep["rows"]:
        lo, hi = r["share_right_ci95"]
        fe = f"{r['false_effect_share']:.1%}" if "false_effect_share" in r else ""
        st = "" if r["strength"] is None else f"{r['strength']:g}"
        lines.append(
            f"| {r['true']} | {st} | {r['datasets']} | {r['share_right']:.1%} | {lo:.1%}-{hi:.1%} | {fe} |"
        )
    return "\n".join(lines) + "\n"


def field_table(rep: dict) -> str:
    """One comparison (:func:`.compare.compare_models`' report, with ``structure`` where known) as
    markdown: every model's leave-one-group-out score and its gain over the null with the gain's
    standard error, the nested selection, the family-wise p of each candidate and the verdict."""
    st = rep.get("structure")
    L = []
    if st is not None:
        L.append(f"Residual beyond noise (structure test): {'yes' if st['beyond_noise'] else 'no'}.")
        L.append("")
    L += [
        f"Scores: {rep['score']}; null model: {rep['null_model']}.",
        "",
        "| model | LOO score [σ] | gain over the null [σ] | its se | rebound gain | range gain |",
        "|---|---|---|---|---|---|",
    ]
    for name, m in rep["models"].items():
        gb = m["gain_by_output"]
        L.append(
            f"| {name} | {m['loo_score']:.3f} | {m['gain_over_null']:+.3f} | {m['gain_se']:.3f} | "
            f"{gb['rebound_pp']['gain']:+.3f} ± {gb['rebound_pp']['gain_se']:.3f} | "
            f"{gb['range_mm']['gain']:+.3f} ± {gb['range_mm']['gain_se']:.3f} |"
        )
    n = rep["nested"]
    L += [
        "",
        f"Nested selection: score {n['selection_score']:.3f} σ against the null's {n['null_score']:.3f} σ, "
        f"gain {n['gain']:+.3f} ± {n['gain_se']:.3f} σ; full data's choice {rep['choice'] or 'none'}, "
        f"chosen in {n['choice_stability']:.0%} of the folds ({', '.join(n['fold_choices'])}); "
        f"best generic discrepancy {n['best_generic_score']:.3f} σ.",
        "",
        "Family-wise p (" + rep["familywise"]["scheme"] + f", {rep['familywise']['permutations']} "
        "rearrangements): "
        + ", ".join(f"{c} {p:.3f}" for c, p in rep["familywise"]["adjusted_p"].items())
        + ".",
        "",
        f"Verdict: {rep['accepted'] or 'nothing added'}; {rep['summary']}.",
    ]
    return "\n".join(L) + "\n"


__all__ = ["field_table", "foreign_pattern", "nested_proof", "proof_table", "strongest", "wilson"]
