"""Where more runs would discriminate (issue 28, item 4): the groups whose next seeds best tell the
loop's null model from its nearest rival.

The nested comparison (:mod:`.compare`) fits, on all groups, the null model (base + offset) and
each candidate with the offset.  The rival is the candidate whose model predicts best beside the
null (the largest leave-one-group-out gain over it, accepted or not).  Per group g and output o the
two models' fitted values differ by D_go (pp, mm).  With C_g check runs a group's residual has
variance sigma_go^2 = s_go^2 / C_g + m_o^2 (s: its class's seed sd of one run, :mod:`.noise`; m:
the measurement sd), so the two models are told apart, in the sense of a likelihood-ratio test of
one against the other, by the noncentrality

    lambda = sum_g sum_o D_go^2 / (s_go^2 / C_g + m_o^2).

Each extra seed of group g raises lambda by D_g^2 (1 / (s^2 / (C_g + 1) + m^2) - 1 / (s^2 / C_g + m^2));
runs are added one at a time to the group where that is largest (greedy, which is optimal here as
each group's gain falls with its C_g).  The report lists each added run with what it bought, and
the bound that no number of seeds passes: the measurement's sd (lambda at C = infinity).  A rival
that predicts what the null predicts (D = 0 everywhere) gains nothing from any run; then the data
cannot tell them apart and the report says so.
"""

from __future__ import annotations

import numpy as np

from .compare import Comparison, loop_inputs, null_argument, with_null


def model_difference(groups, base_rows, J, signatures, bounds, sigma, null, rival) -> np.ndarray:
    """(groups, 2) rival's fitted values minus the null model's, pp and mm (module docstring); J
    in the calibration's stacked units (``compare.loop_inputs``), or None."""
    r, F, Jp = loop_inputs(groups, base_rows, np.zeros((2 * len(groups), 0)) if J is None else J)
    cmp = Comparison(F, sigma, Jp, signatures, bounds, null)
    R = cmp.units(r)
    pred = {}
    for name in (cmp.null, with_null(rival, {"null_model": cmp.null})):
        A = cmp.models[name][0]  # weighted by 1 / sigma
        pred[name] = (A @ cmp.fit(name, R)[0]) / cmp.w
    d = pred[with_null(rival, {"null_model": cmp.null})] - pred[cmp.null]
    n = cmp.n
    return np.column_stack([d[:n], d[n:]])


def allocate(diff, seed_sd, measurement_sd, check_seeds: int, extra_runs: int) -> dict:
    """Greedy allocation of ``extra_runs`` seeds over the groups (module docstring); ``diff``,
    ``seed_sd``: (groups, 2), pp and mm; ``measurement_sd``: (2,)."""
    D2 = np.asarray(diff, float) ** 2
    s2 = np.asarray(seed_sd, float) ** 2
    m2 = np.asarray(measurement_sd, float) ** 2
    C = np.full(len(D2), int(check_seeds), dtype=int)

    def lam(c):
        return float((D2 / (s2 / c[:, None] + m2)).sum())

    start = lam(C)
    bound = float((D2 / np.maximum(m2, 1e-300)).sum()) if np.all(m2 > 0) else float("inf")
    steps = []
    for _ in range(int(extra_runs)):
        gain = (D2 / (s2 / (C[:, None] + 1) + m2) - D2 / (s2 / C[:, None] + m2)).sum(axis=1)
        g = int(np.argmax(gain))
        if gain[g] <= 0:
            break
        C[g] += 1
        steps.append({"group_index": g, "seeds": int(C[g]), "lambda_gain": float(gain[g]), "lambda": lam(C)})
    return {
        "lambda_now": start,
        "lambda_after": lam(C),
        "lambda_bound": bound,
        "runs": steps,
        "seeds": C.tolist(),
    }


def discriminating_design(
    groups, base_rows, J, signatures, bounds, nested, noise, measurement_sd, check_seeds, extra_runs=16
) -> dict | None:
    """The design of the module docstring for one step of the loop: ``noise`` is the step's
    (``noise.fit_noise``), ``nested`` its comparison (``compare.loop_comparison``); J in the
    calibration's stacked units, as the loop has it.  None without a candidate or usable noise."""
    cands = [c for c in (signatures or {}) if c in nested["models"]]
    if not cands or not noise.get("usable"):
        return None
    null = nested["null_model"]
    rival = max(cands, key=lambda c: nested["models"][with_null(c, nested)]["gain_over_null"])
    sigma = np.asarray(noise["sigma"], float)
    null_key = null_argument(null)
    diff = model_difference(groups, base_rows, J, signatures, bounds, sigma, null_key, rival)
    sd = np.array(
        [
            [noise["per_group"][str(g["group"])]["seed_sd"][k] for k in ("rebound_pp", "range_mm")]
            for g in groups
        ]
    )
    out = allocate(diff, sd, measurement_sd, check_seeds, extra_runs)
    for st in out["runs"]:
        st["group"] = groups[st.pop("group_index")]["group"]
    return out | {
        "null": null,
        "rival": rival,
        "difference": diff.tolist(),
        "method": "greedy on the noncentrality of null vs rival, sum D^2 / (seed_sd^2 / C + msd^2)",
    }


def design_lines(d: dict) -> list[str]:
    """report.md lines."""
    L = [
        "",
        f"Where more runs would tell {d['null']} from its nearest rival, {d['rival']} (noncentrality "
        f"{d['lambda_now']:.2f} now; {d['lambda_after']:.2f} after the runs below; at most "
        f"{d['lambda_bound']:.2f} with any number of seeds, the measurement's sd being what is left):",
        "",
        "| added run | to group | its seeds then | noncentrality gained | total |",
        "|---|---|---|---|---|",
    ]
    for i, st in enumerate(d["runs"], 1):
        L.append(
            f"| {i}. | group {st['group']} | {st['seeds']} | {st['lambda_gain']:.3f} | {st['lambda']:.2f} |"
        )
    if not d["runs"]:
        L.append("| - | - | - | 0 (the two models predict the same: no run tells them apart) | - |")
    return L


__all__ = ["allocate", "design_lines", "discriminating_design", "model_difference"]
