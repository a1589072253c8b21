"""How strong must an effect be for the residual analysis to find it?  (``shotcrete loop --power-trials N``)

A synthetic proof with the simulator (:func:`.loop.synthetic_proof`) costs a run per group,
seed and case; at the default preset that is days on 2 cores.  This estimate costs no run:
it takes what a loop has measured at the base fit, the candidates' signatures (step 3), the
base parameters' sensitivities J and the seed spread of a group's check value, and asks the
loop's own two questions of data that differ from the base model by exactly one candidate's
signature column S (one setting), times a strength a, plus noise:

    r = a S + e,   e ~ N(0, sigma) per group and output,

sigma^2 = (seed standard error of a check value)^2 + (assumed measurement sd)^2, the structure
test's own sigma.  Each of ``trials`` data sets goes through the structure test
(:func:`.loop.structure`, J projected out) and, when that finds structure beyond noise, the
ranking (:func:`.loop.rank_candidates`, with its permutation test); the case counts as found
when the candidate it was made with is the one selected.

The ranking sees the signatures in one of two ways: ``exact``, the measured signatures
themselves (as if they carried no noise), and ``noisy``, the signatures plus the noise of a
difference of two independent runs of ``n_sig`` seeds each, N(0, sqrt(2 / n_sig) x one run's
sd).  The signature runs share their seeds with the runs they are paired with, which makes
their noise smaller than that, so ``exact`` and ``noisy`` bracket the loop.

What it leaves out: it is linear by construction (an effect twice as strong moves every group
twice as far, which the simulator need not do; a refit is what checks that) and its noise is
Gaussian with the pooled sigma in every group.  a = 1 is the effect at the value its
signature was run at (for a setting run at both ends of its range: the change from the low
end to the high end).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

STRENGTHS = (0.25, 0.5, 1.0, 2.0)
VIEWS = ("exact", "noisy")


def detection_power(
    groups: list[dict],
    J: np.ndarray,
    signatures: dict,
    seed_se,
    measurement_sd,
    n_sig: int,
    check_seeds: int,
    trials: int = 10,
    strengths=STRENGTHS,
    penalty: float = 0.1,
    alpha: float = 0.05,
    permutations: int = 100,
    seed: int = 2026,
    log=print,
    one_sided: dict | None = None,
) -> dict:
    """The estimate of the module docstring.  ``signatures``: name -> {setting: array (groups,
    2), rebound pp and range mm}, as ranked (``one_sided`` as in ``rank_candidates``); ``seed_se``: (rebound
    pp, range mm) standard error
    of a group's check value (mean of ``check_seeds`` runs).  Returns {"rows": one per view,
    case and strength, "smallest_detected": view -> {candidate: smallest strength found in at
    least half the trials, or None}, "sigma", "signature_sd", and the settings}."""
    from .ranking import rank_candidates
    from .residual import structure

    if trials < 1:
        raise ValueError("trials must be >= 1")
    seed_se = np.asarray(seed_se, dtype=float)
    msd = np.asarray(measurement_sd, dtype=float)
    sigma = np.hypot(seed_se, msd)
    one_run_sd = seed_se * math.sqrt(check_seeds)
    sig_sd = math.sqrt(2.0 / n_sig) * one_run_sd
    n = len(groups)
    zero = [{"rebound_pct": 0.0, "spray_range_mm": 0.0} for _ in groups]
    cases = [("none", None, 0.0)] + [
        (name, s, a) for name, sig in signatures.items() for s in sig for a in strengths
    ]
    names = ["none"] + list(signatures)
    rng = np.random.default_rng(seed)
    rows = []
    for view in VIEWS:
        for name, setting, a in cases:
            truth = (
                np.zeros((n, 2))
                if setting is None
                else a * np.asarray(signatures[name][setting], dtype=float)
            )
            picked, beyond = [], 0
            for t in range(trials):
                r = truth + rng.normal(size=(n, 2)) * sigma
                data = [
                    dict(g) | {"rebound_pct": float(x[0]), "spray_range_mm": float(x[1])}
                    for g, x in zip(groups, r)
                ]
                st = structure(data, {"groups": zero}, tuple(msd), seed_se=tuple(seed_se), J=J)
                if not st["beyond_noise"]:
                    picked.append("none")
                    continue
                beyond += 1
                seen = (
                    signatures
                    if view == "exact"
                    else {
                        k: {
                            s: np.asarray(v, dtype=float) + rng.normal(size=(n, 2)) * sig_sd
                            for s, v in sig.items()
                        }
                        for k, sig in signatures.items()
                    }
                )
                ranked = rank_candidates(
                    data,
                    zero,
                    J,
                    seen,
                    penalty=penalty,
                    alpha=alpha,
                    permutations=permutations,
                    seed=t,
                    sigma=sigma,
                    one_sided=one_sided,
                )
                picked.append(next((c["name"] for c in ranked if c["helps"]), "none"))
            row = {
                "view": view,
                "true": name,
                "setting": setting or "-",
                "strength": a,
                "trials": trials,
                "beyond_noise": beyond,
            } | {k: picked.count(k) for k in names}
            row["correct_share"] = picked.count(name) / trials
            rows.append(row)
        log(
            f"power ({view} signatures): "
            + "; ".join(
                f"{r['true']}{'' if r['setting'] == '-' else ' ' + r['setting']} x {r['strength']:g} "
                f"{r['correct_share']:.0%}"
                for r in rows
                if r["view"] == view
            )
        )
    smallest = {
        v: {
            name: min(
                (
                    r["strength"]
                    for r in rows
                    if r["view"] == v and r["true"] == name and r["correct_share"] >= 0.5
                ),
                default=None,
            )
            for name in signatures
        }
        for v in VIEWS
    }
    return {
        "rows": rows,
        "smallest_detected": smallest,
        "names": names,
        "sigma": sigma.tolist(),
        "signature_sd": sig_sd.tolist(),
        "one_run_sd": one_run_sd.tolist(),
        "trials": trials,
        "strengths": list(strengths),
        "permutations": permutations,
        "penalty": penalty,
        "alpha": alpha,
    }


def write_power(power: dict, out_dir) -> None:
    """``out_dir``/power.csv, power.md and power_exact.png, power_noisy.png (share of trials
    selecting each candidate, per true case)."""
    from .report import _confusion_plot

    out_dir = Path(out_dir)
    rows, names = power["rows"], power["names"]
    with open(out_dir / "power.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    sg, ss = power["sigma"], power["signature_sd"]
    L = [
        "# Detection power of the residual analysis (linear estimate, no new runs)",
        "",
        f"Data = strength x one candidate setting's signature + N(0, sigma), sigma {sg[0]:.2f} pp, "
        f"{sg[1]:.1f} mm "
        f"(a group's check value: seed spread and measurement sd); {power['trials']} data sets per row; "
        f"{power['permutations']} permutations.  Strength 1 = the effect at the value its signature was run "
        "at.  "
        f"Signatures as ranked: 'exact' (the measured ones) or 'noisy' (+ N(0, {ss[0]:.2f} pp, {ss[1]:.1f} "
        "mm), "
        "independent runs' noise).  Columns: how often each was selected ('none': no structure beyond noise, "
        "or no candidate passed).",
        "",
    ]
    for view in VIEWS:
        L += [
            f"## {view} signatures",
            "",
            "| true effect | setting | strength | beyond noise | " + " | ".join(names) + " | correct |",
            "|---|---|---|---|" + "---|" * len(names) + "---|",
        ]
        for r in rows:
            if r["view"] == view:
                L.append(
                    f"| {r['true']} | {r['setting']} | {r['strength']:g} | "
                    f"{r['beyond_noise']}/{r['trials']} | "
                    + " | ".join(str(r[k]) for k in names)
                    + f" | {r['correct_share']:.0%} |"
                )
        sm = power["smallest_detected"][view]
        top = f"not found up to {max(power['strengths']):g}"
        L += [
            "",
            "Smallest strength found in half the trials or more: "
            + "; ".join(f"{k} {top if v is None else format(v, 'g')}" for k, v in sm.items()),
            "",
        ]
        plot_rows = [
            r | {"strength": f"{r['setting']} x {r['strength']:g}" if r["setting"] != "-" else "-"}
            for r in rows
            if r["view"] == view
        ]
        _confusion_plot(
            plot_rows,
            names,
            out_dir / f"power_{view}.png",
            title=f"linear detection power, {view} signatures; sigma {sg[0]:.2f} pp, {sg[1]:.0f} mm;\n"
            f"strength x the signature measured at the base fit, {power['trials']} data sets a row",
        )
    (out_dir / "power.md").write_text("\n".join(L))


def loop_power(
    groups,
    J,
    signatures,
    st,
    n_sig,
    check_seeds,
    measurement_sd,
    trials,
    penalty,
    alpha,
    out_dir,
    log,
    one_sided=None,
) -> dict | None:
    """The detection-power estimate at the base fit (:mod:`.power`), with the seed spread the
    base structure test ``st`` used, or None (logged) when that spread is not known."""
    from .residual import OUTPUTS

    se = [st[nm]["seed_se"] for _, nm, _ in OUTPUTS]
    if not all(np.isfinite(se)):
        log(
            "loop: no power estimate: the seed spread of a check value is not measured (one check seed and "
            "no "
            "signature runs at the fit to borrow it from)"
        )
        return None
    log(f"loop: detection power, {trials} synthetic residuals per case (no new runs)")
    pw = detection_power(
        groups,
        J,
        signatures,
        se,
        measurement_sd,
        n_sig,
        check_seeds,
        trials=trials,
        penalty=penalty,
        alpha=alpha,
        log=log,
        one_sided=one_sided,
    )
    write_power(pw, out_dir)
    return pw
