"""Whether the loop's added effects gained more than noise (``report.json``
"gain_exceeds_seed_spread", issue 28; the audit's bug B5).

Before, the key compared the in-sample MAE difference of the base and the final fit with the
mean 95 % half-width of one group's check mean: an in-sample figure (biased towards more
parameters) against a single group's spread (the wrong scale: a mean over groups has a smaller
one).  Now it is out of sample and paired over the groups: for each output, the gain of each added
effect at the step it was added, in sigma, against its standard error (sd of the per-group gains
/ sqrt(groups)).  An effect the nested comparison chose brings the nested selection's gain over
the null model (the choice of effect made without the held-out group); one added otherwise
(``--add``, or the ranking's verdict) the leave-one-group-out gain of its fixed model (the
candidate with the null's discrepancy) over the null.  True for an output when every added
effect's gain exceeds its standard error there; False when no effect was added (the final model
is the base: no gain).  Both are the comparison's figures (the linearised models at the fit
before the effect, in sigma), not the refit's measured errors, which are reported beside them
("base_error", "final_error"; the refit's own out-of-sample error measured by the simulator needs
runs at each held-out group's refit, not done).  The seed spread the old key compared with is
still reported ("seed_spread_ci95")."""

from __future__ import annotations

import numpy as np

from .compare import with_null
from .residual import BORROWED_SOURCE

BASIS = (
    "per output, the out-of-sample gain of each added effect over the null model (nested selection, or the "
    "fixed model for an effect added otherwise), in sigma, paired over the groups: gain > its standard error"
)
OUTPUT_KEYS = ("rebound_pp", "range_mm")
TOL = 1e-9  # a gain of 0 +- round-off (an amplitude held at its bound) is no gain


def out_of_sample_gain(selected: list[str], nested_scores: list[dict]) -> list[dict]:
    """One entry per added effect: {effect, step, basis, rebound_pp: {gain, gain_se}, range_mm: ...}
    (``selected[i]`` was added after ``nested_scores[i]``)."""
    out = []
    for i, name in enumerate(selected):
        ns = nested_scores[i] if i < len(nested_scores) else None
        if ns is None:
            continue
        if ns.get("choice") == name:
            by, basis = ns["nested"]["gain_by_output"], "nested selection"
        else:
            by, basis = (
                ns["models"][with_null(name, ns)]["gain_by_output"],
                f"fixed model {with_null(name, ns)}",
            )
        out.append(
            {"effect": name, "step": ns.get("step", i + 1), "basis": basis} | {k: by[k] for k in OUTPUT_KEYS}
        )
    return out


def gain_exceeds(gains: list[dict]) -> dict:
    """output -> bool: every added effect's gain > its standard error (False without one)."""
    return {
        k: bool(gains) and all(g[k]["gain"] > max(g[k]["gain_se"], TOL) for g in gains) for k in OUTPUT_KEYS
    }


def seed_spread(
    rep: dict, borrowed: list, n_groups: int, dof_seeds: int, step: int
) -> tuple[dict, str | None]:
    """The mean 95 % half-width of a group's check mean (rebound pp, range mm) at the last fit ``rep``,
    from its check runs, or with one check seed from the replicates ``borrowed`` (se, step) with
    Student t on ``n_groups`` x (``dof_seeds``) degrees of freedom; and its source (None: unknown)."""

    def mean_ci(key):
        h = [r[key] for r in rep["groups"] if np.isfinite(r[key])]
        return float(np.mean(h)) if h else None

    spread = {"rebound_pp": mean_ci("rebound_pct_ci95"), "range_mm": mean_ci("spray_range_mm_ci95")}
    source = "check runs"
    if None in spread.values() and borrowed[0] is not None:
        from scipy import stats

        t = float(stats.t.ppf(0.975, n_groups * dof_seeds))
        spread = {"rebound_pp": t * borrowed[0][0], "range_mm": t * borrowed[0][1]}
        source = BORROWED_SOURCE + ("" if borrowed[1] == step else f" of step {borrowed[1]}")
    return spread, source if spread["rebound_pp"] is not None else None


__all__ = ["BASIS", "gain_exceeds", "out_of_sample_gain", "seed_spread"]
