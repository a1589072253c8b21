"""Model comparison by honest out-of-sample prediction (issue 28; ``../shared/LOOP-AUDIT.md``).

The residual of the base fit, r (per group: rebound pp, range mm), is explained by competing
linear models, every value in units of its noise sd sigma:

* ``base``: r ~ J dp (re-tuning the base parameters; J their sensitivities, none if not given);
* a **generic discrepancy** of low order: ``offset`` (one free constant per output) and
  ``offset+linear`` (that plus a slope per output on each design factor: size, distance, angle);
* ``<candidate>``: base plus the candidate's signatures (its response per group at unit
  amplitude), each amplitude bounded to the setting's plausible range;
* ``<candidate>+<discrepancy>``: base, the null model's discrepancy and the candidate.

Each model is scored by leave-one-group-out (both outputs of a group left out together, every
coefficient refitted on the other groups): the mean over groups of the mean absolute error of
the held-out group's two values, in sigma.  The **null model** is base + the discrepancy
(``null``, default the offset): an effect must beat "a discrepancy of this shape", not nothing.

The **choice** of an effect is scored nested: for each held-out group k, the model of the family
{null, null + each candidate} with the lowest leave-one-group-out score on the other groups is
chosen without k, refitted without k and used to predict k; the mean of these errors is the
selection's out-of-sample score, and its gain over the null's, paired per group, has standard
error sd(d_k) / sqrt(n).  The **family-wise** test across candidates permutes the null model's
residuals over the groups and flips their signs (Freedman-Lane; both outputs of a group move
together), adds them to the null model's fitted values, and takes the maximum over candidates
of each one's gain over the null (single-step max-T; Westfall & Young 1993): p of a candidate =
share of rearrangements whose maximum gain is at least its own.

An effect is **accepted** when it is the full data's choice, the nested gain exceeds its standard
error, its family-wise p < ``alpha``, and the selection's nested score is below the best score of
every generic discrepancy (base, offset, offset + linear): a candidate whose pattern a linear
trend in the factors predicts as well is not credited with it (with the offset null alone, an
offset plus main effects of the factors was traced to a candidate in 23 % of synthetic data sets;
with this gate in 0 of 200, ``tests/app/test_compare.py``).  Every fit is exact bounded least
squares, vectorised over many residuals at once, so that a proof can run hundreds of data sets in
seconds (:mod:`.nested_proof`).  Pure numpy; no simulator run.
"""

from __future__ import annotations

import itertools

import numpy as np

from .residual import FACTORS
from .surrogate import RANGE_SCALE_MM, REBOUND_SCALE_PP

DISCREPANCIES = ("none", "offset", "linear")
_DISC_NAME = {"none": "base", "offset": "offset", "linear": "offset+linear"}
METHOD = "nested leave-one-group-out against a generic discrepancy, Freedman-Lane max-T (permutations, flips)"


def _solve(A, lo, hi, R, train, test, coef=False):
    """Bounded least squares of R[:, train] on A[train] with lo <= x <= hi, for every row of R at
    once.  Exact: every combination of the bounded columns being free, at their lower or at their
    upper bound is solved with the others free (pseudo-inverse), and the feasible one of least
    squared error taken (the optimum is one of them).  The unconstrained solution comes first:
    where it is feasible it is the optimum, and only the other rows try the combinations.
    Returns (predictions R_hat[:, test], the squared errors on train, and with ``coef`` the
    coefficients: rows of R, columns of A; else None)."""
    Nr, p = R.shape[0], A.shape[1]
    At, Aq = A[train], A[test]
    Rt = R[:, train]
    bounded = [j for j in range(p) if np.isfinite(lo[j]) or np.isfinite(hi[j])]
    states = [
        ["free"] + (["lo"] if np.isfinite(lo[j]) else []) + (["hi"] if np.isfinite(hi[j]) else [])
        for j in bounded
    ]
    best = np.full(Nr, np.inf)
    pred = np.zeros((Nr, len(test)))
    out = np.zeros((Nr, p)) if coef else None
    rows = np.arange(Nr)
    for ci, combo in enumerate(itertools.product(*states)):
        fixed = {j: (lo[j] if s == "lo" else hi[j]) for j, s in zip(bounded, combo) if s != "free"}
        free = [j for j in range(p) if j not in fixed]
        fj = list(fixed)
        fv = np.array([fixed[j] for j in fj])
        Af = At[:, free]
        if free:  # pseudo-inverse by the SVD, whose left vectors also give the error cheaply
            U, sv, Vt = np.linalg.svd(Af, full_matrices=False)
            keep = sv > 1e-10 * sv.max() if sv.size and sv.max() > 0 else np.zeros(sv.size, dtype=bool)
            U, sv, Vt = U[:, keep], sv[keep], Vt[keep]
            P = (Vt.T / sv) @ U.T
        else:
            U, P = np.zeros((len(train), 0)), np.zeros((0, len(train)))
        Rr = Rt[rows] - (At[:, fj] @ fv if fj else 0.0)
        ok = np.ones(len(rows), dtype=bool)
        for col, j in enumerate(free):
            if j in bounded:
                xb = Rr @ P[col]
                tol = 1e-9 * (1.0 + max(abs(v) for v in (lo[j], hi[j]) if np.isfinite(v)))
                ok &= (xb >= lo[j] - tol) & (xb <= hi[j] + tol)
        proj = Rr @ U
        obj = np.einsum("ij,ij->i", Rr, Rr) - np.einsum("ij,ij->i", proj, proj)
        thr = best[rows].copy()
        fin = np.isfinite(thr)
        thr[fin] -= 1e-12 * (1.0 + np.abs(thr[fin]))
        take = ok & (obj < thr)
        if take.any():
            tr = rows[take]
            best[tr] = obj[take]
            pred[tr] = Rr[take] @ (Aq[:, free] @ P).T + (Aq[:, fj] @ fv if fj else 0.0)
            if coef:
                out[np.ix_(tr, fj)] = fv
                out[np.ix_(tr, free)] = Rr[take] @ P.T
        if ci == 0:  # the unconstrained optimum, where feasible, is the constrained one
            rows = rows[~ok]
            if not len(rows):
                break
    return pred, best, out


class Comparison:
    """The models of the module docstring on one design, to score many residuals.

    ``factors``: (groups, k) design factors (a constant factor is dropped); ``sigma``: the noise
    sd, (rebound pp, range mm) or one pair per group (groups, 2); ``J``: (2 groups, d) the base
    parameters' sensitivities in pp (rows 0..n-1) and mm (rows n..2n-1) per unit of each, or None;
    ``signatures``: name -> {setting: (groups, 2) response at unit amplitude, pp and mm};
    ``bounds``: name -> {setting: (lo, hi)} the amplitude's plausible range (None: unbounded);
    ``null``: the discrepancy of the null model, one of ``DISCREPANCIES``."""

    def __init__(self, factors, sigma, J=None, signatures=None, bounds=None, null="offset"):
        if null not in DISCREPANCIES:
            raise ValueError(f"null must be one of {DISCREPANCIES}, not {null!r}")
        F = np.asarray(factors, dtype=float)
        n = F.shape[0]
        self.n = n
        s = np.broadcast_to(np.asarray(sigma, dtype=float), (n, 2))
        self.sigma = np.array(s)
        self.w = np.concatenate([1.0 / s[:, 0], 1.0 / s[:, 1]])
        base = np.zeros((2 * n, 0)) if J is None else np.asarray(J, dtype=float)
        ones = np.kron(np.eye(2), np.ones((n, 1)))
        Fc = F[:, np.ptp(F, axis=0) > 0]
        Fc = (Fc - Fc.mean(axis=0)) / (np.ptp(Fc, axis=0) / 2)
        disc = {
            "none": np.zeros((2 * n, 0)),
            "offset": ones,
            "linear": np.column_stack([ones, np.kron(np.eye(2), Fc)]),
        }
        self.null = _DISC_NAME[null]
        self.models: dict[str, tuple] = {}
        for d, D in disc.items():
            self._add(_DISC_NAME[d], None, np.column_stack([base, D]), [])
        self.candidates = list(signatures or {})
        self.settings = {}
        for name, sig in (signatures or {}).items():
            S = np.column_stack(
                [np.concatenate([np.asarray(v)[:, 0], np.asarray(v)[:, 1]]) for v in sig.values()]
            )
            b = [((bounds or {}).get(name, {}).get(st)) or (-np.inf, np.inf) for st in sig]
            self.settings[name] = list(sig)
            self._add(name, name, np.column_stack([base, S]), b)
            if null != "none":
                self._add(f"{name}+{self.null}", name, np.column_stack([base, disc[null], S]), b)
        self.family = [self.null] + [f"{c}+{self.null}" if null != "none" else c for c in self.candidates]

    def _add(self, name, effect, A, b):
        p = A.shape[1]
        lo, hi = np.full(p, -np.inf), np.full(p, np.inf)
        for i, (l, h) in enumerate(b):
            lo[p - len(b) + i], hi[p - len(b) + i] = l, h
        self.models[name] = (A * self.w[:, None], lo, hi, effect)

    def units(self, r) -> np.ndarray:
        """Residuals (groups, 2) or (data sets, groups, 2), pp and mm -> (data sets, 2 groups) in sigma."""
        r = np.asarray(r, dtype=float)
        r = r[None] if r.ndim == 2 else r
        return np.concatenate([r[..., 0], r[..., 1]], axis=1) * self.w

    def _rows(self, groups):
        g = np.asarray(groups)
        return np.concatenate([g, g + self.n])

    def loo_outputs(self, name, R, groups=None) -> np.ndarray:
        """(data sets, held-out groups, 2 outputs): the absolute error in sigma of each group's
        rebound and range held out of the fit of model ``name`` on ``groups`` (default all)."""
        A, lo, hi, _ = self.models[name]
        groups = list(range(self.n)) if groups is None else list(groups)
        err = np.zeros((R.shape[0], len(groups), 2))
        for i, k in enumerate(groups):
            rest = [g for g in groups if g != k]
            pred, _, _ = _solve(A, lo, hi, R, self._rows(rest), self._rows([k]))
            err[:, i] = np.abs(R[:, self._rows([k])] - pred)
        return err

    def loo(self, name, R, groups=None) -> np.ndarray:
        """(data sets, held-out groups): the mean absolute error in sigma of each group held out of
        the fit of model ``name`` on ``groups`` (default all)."""
        return self.loo_outputs(name, R, groups).mean(axis=2)

    def nested_outputs(self, R, choice) -> np.ndarray:
        """(data sets, groups, 2): the selection's absolute errors per output, each fold's model
        ``choice`` (``nested``'s, index into ``family``) refitted without the held-out group."""
        err = np.zeros((R.shape[0], self.n, 2))
        for k in range(self.n):
            rest = [g for g in range(self.n) if g != k]
            for c in np.unique(choice[:, k]):
                rows = np.flatnonzero(choice[:, k] == c)
                A, lo, hi, _ = self.models[self.family[c]]
                pred = _solve(A, lo, hi, R[rows], self._rows(rest), self._rows([k]))[0]
                err[rows, k] = np.abs(R[rows][:, self._rows([k])] - pred)
        return err

    def fit(self, name, R) -> np.ndarray:
        """Coefficients of model ``name`` fitted on every group (data sets, columns)."""
        A, lo, hi, _ = self.models[name]
        rows = self._rows(range(self.n))
        return _solve(A, lo, hi, R, rows, rows[:1], coef=True)[2]

    def nested(self, R) -> tuple[np.ndarray, np.ndarray]:
        """The selection's errors (data sets, groups) and choices (index into ``family``): for each
        held-out group, the family's model of least leave-one-group-out score on the others (ties
        to the null), refitted on the others, predicts it."""
        M, n = len(self.family), self.n
        err = np.zeros((R.shape[0], n))
        choice = np.zeros((R.shape[0], n), dtype=int)
        for k in range(n):
            rest = [g for g in range(n) if g != k]
            inner = np.stack([self.loo(m, R, rest).mean(axis=1) for m in self.family])
            ch = np.argmin(inner - 1e-12 * (np.arange(M) == 0)[:, None], axis=0)
            preds = np.stack(
                [_solve(*self.models[m][:3], R, self._rows(rest), self._rows([k]))[0] for m in self.family]
            )
            pick = preds[ch, np.arange(R.shape[0])]
            err[:, k] = np.abs(R[:, self._rows([k])] - pick).mean(axis=1)
            choice[:, k] = ch
        return err, choice

    def gains(self, R) -> np.ndarray:
        """(candidates, data sets): each candidate's leave-one-group-out gain over the null model."""
        null = self.loo(self.null, R).mean(axis=1)
        return np.stack([null - self.loo(m, R).mean(axis=1) for m in self.family[1:]]).reshape(-1, R.shape[0])

    def familywise(self, R, permutations=999, seed=0, blocks=None, scheme="both") -> np.ndarray:
        """(candidates, data sets): single-step max-T adjusted p of each candidate's gain, under
        Freedman-Lane rearrangements of the null model's residuals (Winkler et al. 2014): with
        ``scheme`` "permute" over the groups (within ``blocks``, a label per group, where given:
        e.g. the aggregate class, whose noise differs), "flip" their signs per group (symmetric
        errors), or "both".  Both outputs of a group move together.  Permutations alone cannot
        confirm a main-effect pattern on 8 groups however strong: a 4/4 split is mapped onto
        itself or its reverse by 2 x 4! 4! / 8! = 2.9 % of them, so its p stays near 0.03 and its
        max over candidates near 0.05 (a strong cushion's distance pattern: p 0.054); with sign
        flips the floor is 2 / 2^8 = 0.8 %."""
        if scheme not in ("permute", "flip", "both"):
            raise ValueError(f"scheme must be permute, flip or both, not {scheme!r}")
        if not self.candidates:
            return np.zeros((0, R.shape[0]))
        n, Nd = self.n, R.shape[0]
        A0 = self.models[self.null][0]
        H = A0 @ np.linalg.pinv(A0, rcond=1e-10) if A0.shape[1] else np.zeros((2 * n, 2 * n))
        fitted = R @ H.T
        E = R - fitted
        rng = np.random.default_rng(seed)
        labels = (
            np.zeros(n, dtype=int)
            if blocks is None
            else np.unique(np.asarray(blocks), return_inverse=True)[1]
        )
        perms = np.tile(np.arange(n), (permutations, 1))
        signs = np.ones((permutations, n))
        for b in range(permutations):
            if scheme != "flip":
                for lab in np.unique(labels):
                    idx = np.flatnonzero(labels == lab)
                    perms[b, idx] = idx[rng.permutation(len(idx))]
            if scheme != "permute":
                signs[b] = rng.choice([-1.0, 1.0], size=n)
        T = self.gains(R)
        tmax = np.empty((Nd, permutations))
        chunk = max(1, 20000 // max(1, Nd))
        for s in range(0, permutations, chunk):
            P, Sg = perms[s : s + chunk], signs[s : s + chunk]
            rows = np.concatenate([P, P + n], axis=1)  # (b, 2n): both outputs of a group move together
            flip = np.concatenate([Sg, Sg], axis=1)
            Rp = (fitted[:, None, :] + E[:, rows] * flip[None]).reshape(-1, 2 * n)
            tmax[:, s : s + len(P)] = self.gains(Rp).max(axis=0).reshape(Nd, len(P))
        return (1 + (tmax[None] >= T[:, :, None] - 1e-12).sum(axis=2)) / (permutations + 1)

    def evaluate(
        self, R, permutations=999, seed=0, alpha=0.05, blocks=None, every_p=False, scheme="both"
    ) -> dict:
        """Everything the verdict needs, for every residual of R at once: arrays per data set.  The
        permutations are run only for the data sets that pass the other tests (the rest cannot be
        accepted; their p is NaN) unless ``every_p``."""
        n = self.n
        err_null = self.loo(self.null, R)
        err_sel, choice = self.nested(R)
        d = err_null - err_sel
        gain = d.mean(axis=1)
        se = d.std(axis=1, ddof=1) / np.sqrt(n)
        scores = np.stack([self.loo(m, R).mean(axis=1) for m in self.family])
        full = np.argmin(scores - 1e-12 * (np.arange(len(self.family)) == 0)[:, None], axis=0)
        generic = np.stack([self.loo(m, R).mean(axis=1) for m in _DISC_NAME.values()]).min(axis=0)
        beats = err_sel.mean(axis=1) < generic
        need = np.ones(len(R), dtype=bool) if every_p else (full > 0) & (gain > se) & beats
        p_adj = np.full((len(self.candidates), len(R)), np.nan)
        if need.any():
            p_adj[:, need] = self.familywise(R[need], permutations, seed, blocks, scheme)
        p_choice = np.array([p_adj[c - 1, i] if c > 0 else 1.0 for i, c in enumerate(full)])
        accepted = need & (full > 0) & (gain > se) & beats & (p_choice < alpha)
        return {
            "generic_score": generic,
            "beats_generic": beats,
            "err_null": err_null,
            "err_selection": err_sel,
            "fold_choice": choice,
            "nested_gain": gain,
            "nested_gain_se": se,
            "choice": full,
            "p_adjusted": p_adj,
            "p_choice": p_choice,
            "accepted": accepted,
        }


def compare_models(
    residual,
    sigma,
    factors,
    J=None,
    signatures=None,
    bounds=None,
    null="offset",
    permutations=999,
    alpha=0.05,
    seed=0,
    blocks=None,
    scheme="both",
) -> dict:
    """The comparison of the module docstring for one residual (groups, 2: pp, mm): a report of
    plain numbers (JSON-ready).  ``models``: every model's leave-one-group-out score in sigma,
    its gain over the null and the standard error of that gain (paired per group); ``nested``:
    the selection's score, the null's, the gain and its standard error, the model chosen in each
    fold and the share of folds that chose the full data's choice; ``familywise``: the adjusted
    p of each candidate; ``accepted``: the effect added, or None."""
    cmp = Comparison(factors, sigma, J, signatures, bounds, null)
    R = cmp.units(residual)
    ev = cmp.evaluate(R, permutations, seed, alpha, blocks, every_p=True, scheme=scheme)
    n = cmp.n
    null_err = ev["err_null"][0]
    null_out = cmp.loo_outputs(cmp.null, R)[0]
    models = {}
    for name in cmp.models:
        eo = cmp.loo_outputs(name, R)[0]
        e = eo.mean(axis=1)
        d = null_err - e
        models[name] = {
            "loo_score": float(e.mean()),
            "gain_over_null": float(d.mean()),
            "gain_se": float(d.std(ddof=1) / np.sqrt(n)),
            "per_group": e.tolist(),
            "gain_by_output": _by_output(null_out - eo),
        }
    sel_out = cmp.nested_outputs(R, ev["fold_choice"])[0]
    ch = int(ev["choice"][0])
    chosen = cmp.family[ch]
    effect = cmp.models[chosen][3]
    amps = {}
    if effect is not None:
        x = cmp.fit(chosen, R)[0]
        amps = dict(zip(cmp.settings[effect], x[-len(cmp.settings[effect]) :].tolist()))
    folds = [cmp.models[cmp.family[c]][3] or "none" for c in ev["fold_choice"][0]]
    accepted = effect if bool(ev["accepted"][0]) else None
    # candidates that, alone (base + candidate within its plausible range, no free constant), predict
    # as well as the null's discrepancy, within one standard error: what could make the offset
    alike = [c for c in cmp.candidates if models[c]["gain_over_null"] > -max(models[c]["gain_se"], 1e-12)]
    return {
        "summary": _summary(cmp.null, models, accepted, nested_gain=ev["nested_gain"][0], alike=alike),
        "as_good_as_the_null_alone": alike,
        "method": METHOD,
        "score": "leave-one-group-out mean absolute error per group, in sigma",
        "sigma": cmp.sigma.tolist(),
        "null_model": cmp.null,
        "models": models,
        "nested": {
            "selection_score": float(ev["err_selection"][0].mean()),
            "null_score": float(null_err.mean()),
            "gain": float(ev["nested_gain"][0]),
            "gain_se": float(ev["nested_gain_se"][0]),
            "gain_by_output": _by_output(null_out - sel_out),
            "fold_choices": folds,
            "choice_stability": folds.count(effect or "none") / n,
            "best_generic_score": float(ev["generic_score"][0]),
            "beats_every_generic_discrepancy": bool(ev["beats_generic"][0]),
        },
        "familywise": {
            "permutations": int(permutations),
            "scheme": f"Freedman-Lane under the null model ({scheme}), max over candidates",
            "adjusted_p": {c: float(p) for c, p in zip(cmp.candidates, ev["p_adjusted"][:, 0])},
        },
        "choice": effect,
        "choice_amplitudes": amps,
        "accepted": accepted,
        "alpha": alpha,
    }


def _by_output(d) -> dict:
    """Paired gains (groups, 2 outputs) in sigma -> {output: {gain: mean, gain_se: sd / sqrt(n)}}."""
    n = d.shape[0]
    return {
        k: {"gain": float(d[:, i].mean()), "gain_se": float(d[:, i].std(ddof=1) / np.sqrt(n))}
        for i, k in enumerate(("rebound_pp", "range_mm"))
    }


def _summary(null, models, accepted, nested_gain, alike) -> str:
    """One sentence: what the comparison found."""
    if accepted:
        return f"{accepted} predicts the held-out groups better than the {null} and every generic discrepancy"
    if null == "base":
        return "no candidate predicts the held-out groups better than the base model"
    b, d = models["base"], models[null]
    s = (
        f"no candidate's pattern beats a free {null} out of sample (nested gain {nested_gain:+.2f} sigma); "
        f"the {null} predicts at {d['loo_score']:.2f} sigma against the base model's {b['loo_score']:.2f}"
    )
    if alike:
        s += f"; alone within its plausible range, as well as the {null}: " + ", ".join(alike)
    return s


def null_argument(model: str) -> str:
    """The ``null`` argument (``none``, ``offset``, ``linear``) whose model is named ``model``
    (``base``, ``offset``, ``offset+linear``: a report's ``null_model``)."""
    return {v: k for k, v in _DISC_NAME.items()}[model]


def with_null(name: str, nested: dict) -> str:
    """The name of candidate ``name``'s model with the null's discrepancy in report ``nested``."""
    return name if nested["null_model"] == "base" else f"{name}+{nested['null_model']}"


def loop_inputs(groups, base_rows, J):
    """What a loop step compares: the residual (groups, 2: pp, mm) against the base fit's check
    runs, the design factors, and J converted from the calibration's stacked units to pp and mm."""
    r = np.array(
        [
            [g["rebound_pct"] - b["rebound_pct"], g["spray_range_mm"] - b["spray_range_mm"]]
            for g, b in zip(groups, base_rows)
        ]
    )
    F = [[g[f] for f in FACTORS] for g in groups]
    Jp = np.asarray(J) * np.repeat([REBOUND_SCALE_PP, RANGE_SCALE_MM], len(groups))[:, None]
    return r, F, Jp


def loop_comparison(
    groups, base_rows, J, signatures, bounds, sigma, null, permutations, alpha, sigma_source=None
) -> dict:
    """The comparison of one step of ``loop.run_loop`` (its inputs from :func:`loop_inputs`), in
    units of ``sigma`` (rebound pp, range mm, or one such pair per group: ``noise.class_noise``;
    the calibration's 1 pp and 10 mm where it is not measured, said in ``sigma_source``)."""
    r, F, Jp = loop_inputs(groups, base_rows, J)
    s = np.asarray(sigma, dtype=float)
    known = bool(np.all(np.isfinite(s)) and np.min(s) > 0)
    sig = s if known else [REBOUND_SCALE_PP, RANGE_SCALE_MM]
    rep = compare_models(
        r,
        sig,
        F,
        J=Jp,
        signatures=signatures,
        bounds=bounds,
        null=null,
        permutations=permutations,
        alpha=alpha,
    )
    rep["sigma_source"] = (
        (sigma_source or "the structure test's sigma") if known else "not measured: the calibration's units"
    )
    return rep


def amplitude_bounds(candidate, ends: dict) -> dict:
    """Setting -> (lo, hi): the plausible range of a candidate's amplitude, in units of its
    signature.  ``ends``: setting -> the values it was run at, or {value: (groups, 2) with -
    without at it} (``ranking.candidate_signatures``' ends).  A setting run at one end v
    (signature = with - without at v) has a = (value - off) / (v - off) over its range.  One run
    at both ends (signature = hi-end - lo-end, the secant) reaches, at each end, that end's own
    measured effect: a = its projection on the secant (in the calibration's 1 pp and 10 mm), and
    the range is the hull of those and 0; so an effect that acts on one side of "off" only reaches
    its full size (a = -1 or 1), where the linear values (value - off) / (hi - lo), used without
    the arrays, would cap it at the share of the range on that side."""
    out = {}
    for s, (lo, hi) in candidate.ranges.items():
        off = candidate.off[s]
        e = ends[s]
        vals = sorted(e)
        span = (vals[0] - off) if len(vals) == 1 else (vals[-1] - vals[0])
        a, b = (lo - off) / span, (hi - off) / span
        if len(vals) == 2 and isinstance(e, dict):
            w = np.array([1.0 / REBOUND_SCALE_PP, 1.0 / RANGE_SCALE_MM])
            lo_e, hi_e = (np.asarray(e[v], dtype=float) * w for v in vals)
            sec = hi_e - lo_e
            ss = float((sec**2).sum())
            if ss > 0:
                pa, pb = float((lo_e * sec).sum() / ss), float((hi_e * sec).sum() / ss)
                a, b = min(pa, pb, 0.0), max(pa, pb, 0.0)
        out[s] = (float(min(a, b)), float(max(a, b)))
    return out


__all__ = [
    "Comparison",
    "DISCREPANCIES",
    "METHOD",
    "amplitude_bounds",
    "compare_models",
    "loop_comparison",
    "null_argument",
    "with_null",
]
