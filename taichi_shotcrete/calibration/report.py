"""The loop's report: ``report.md`` (errors before and after, the ranking, the signature
tables), the residual and before/after plots, and the confusion-table plot of the synthetic
proof and the detection power."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .confirm import confirmation_line
from .design import design_lines
from .discriminate import discriminate_lines
from .noise import noise_table
from .residual import FACTORS, OUTPUTS


def _nested_tables(rep: dict) -> list[str]:
    """The nested comparison of each step (``report.json`` "nested_scores"), which decides."""
    L = []
    for ns in rep.get("nested_scores") or []:
        nn, fw = ns["nested"], ns["familywise"]["adjusted_p"]
        L += [
            "",
            f"Nested comparison, step {ns['step']} (leave-one-group-out mean absolute error per group in "
            f"sigma, {ns.get('sigma_source', '')}; null model: {ns['null_model']}). The choice of effect "
            f"made without the held-out group: score {nn['selection_score']:.3f} against the null's "
            f"{nn['null_score']:.3f}, gain {nn['gain']:+.3f} +- {nn['gain_se']:.3f} (paired over the "
            f"groups), chosen in the folds: {', '.join(nn['fold_choices'])}; best generic discrepancy "
            f"{nn['best_generic_score']:.3f}. Accepted: **{ns['accepted'] or 'none'}**: {ns['summary']}.",
            "",
            "| model | LOO score | gain over the null | se | family-wise p |",
            "|---|---|---|---|---|",
        ]
        for name, m in ns["models"].items():
            eff = name.split("+")[0]
            p = f"{fw[eff]:.3f}" if eff in fw and name.endswith("+" + ns["null_model"]) else ""
            L.append(
                f"| {name} | {m['loo_score']:.3f} | {m['gain_over_null']:+.3f} | {m['gain_se']:.3f} | {p} |"
            )
        if ns.get("noise"):
            L += noise_table(ns["noise"])
        if ns.get("design"):
            L += design_lines(ns["design"])
        if ns.get("discriminating_runs"):
            L += discriminate_lines(ns["discriminating_runs"])
    return L


def _markdown(rep: dict) -> str:
    b, f = rep["base_error"], rep["final_error"]
    sp = rep["seed_spread_ci95"]
    L = [
        "# Residual analysis (shotcrete loop)",
        "",
        f"Verdict: **{rep['verdict']}**; effects added: "
        + (", ".join(rep["selected_effects"]) or "none")
        + (
            f" ({', '.join(rep['forced'])} as asked with --add, whatever the ranking said: see the table)"
            if rep.get("forced")
            else ""
        ),
        "",
        "| | in-sample rebound [pp] | in-sample range [mm] | LOO rebound [pp] | LOO range [mm] |",
        "|---|---|---|---|---|",
        f"| base model | {b['in_sample']['rebound_pp']:.2f} | {b['in_sample']['range_mm']:.1f} | "
        f"{b['loo']['rebound_pp']:.2f} | {b['loo']['range_mm']:.1f} |",
        f"| final model | {f['in_sample']['rebound_pp']:.2f} | {f['in_sample']['range_mm']:.1f} | "
        f"{f['loo']['rebound_pp']:.2f} | {f['loo']['range_mm']:.1f} |",
        "",
    ]
    if rep.get("confirmation"):
        L += [
            confirmation_line(rep["confirmation"])
            + (f" ({', '.join(rep['dropped_effects'])})." if rep.get("dropped_effects") else "."),
            "",
        ]
    L += [
        (
            f"Seed spread (mean 95 % CI half-width of a group's mean, from the "
            f"{rep.get('seed_spread_source') or 'check runs'}): rebound {sp['rebound_pp']:.2f} pp, "
            f"range {sp['range_mm']:.1f} mm."
            if sp["rebound_pp"] is not None and sp["range_mm"] is not None
            else "Seed spread of a group's check mean: not measured (one check seed); the structure test "
            "below borrows it from the signature's runs at the fit when they were run first (default), else "
            "is the F test alone."
        )
        + _gain_line(rep),
        "",
        "Scores in units of "
        + (rep["candidates"][0].get("score_units", "calibration (1 pp, 10 mm)") if rep["candidates"] else "-")
        + " per group and output.",
        "",
        "| step | candidate | LOO score | gain | penalised | p | amplitudes | helps |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in rep["candidates"]:
        amps = ", ".join(f"{k} {v:.2f}" for k, v in c["amplitudes"].items())
        L.append(
            f"| {c['step']} | {c['name']} | {c['loo_score']:.3f} | {c['gain']:.3f} | "
            f"{c['penalised_gain']:.3f} | "
            f"{c['p_value']:.3f} | {amps} | {c['helps']}{' (added as asked)' if c.get('forced') else ''} |"
        )
    L += [
        "",
        "An amplitude is the multiple of a setting's signature that the ranking's fit takes: of its "
        "with - without at the value run, or, for a setting run at both ends of its range, of the change "
        "from "
        "the low end to the high end.",
    ]
    L += _nested_tables(rep)
    L += _signature_tables(rep)
    L += [
        "",
        "Structure of the residual at each step (F test on the factors, chi-square against the seed spread):",
        "",
    ]
    for h in rep["history"]:
        s = h["structure"]
        L.append(
            f"- step {h['step']} ({h['added'] or 'base'}): rebound factor p "
            f"{s['rebound_pp']['factor_p']:.3f}, "
            f"chi2 p {s['rebound_pp']['chi2_p']:.3g}; range factor p {s['range_mm']['factor_p']:.3f}, "
            f"chi2 p {s['range_mm']['chi2_p']:.3g}; beyond noise: {s['beyond_noise']} (sigma "
            f"{s['rebound_pp']['sigma']:.2f} pp, {s['range_mm']['sigma']:.1f} mm, "
            f"from the {s['rebound_pp'].get('seed_spread_source', 'check runs')} and the measurement sd)"
        )
    L += ["", "Fitted: " + ", ".join(f"`{k}` = {v:.4g}" for k, v in rep["final_fitted"].items()), ""]
    if rep.get("cost"):
        c = rep["cost"]
        L += [
            f"Cost: {c['runs']} runs, {c['core_s']:.0f} core-seconds ({c['core_s'] / 3600:.2f} core-hours) "
            f"from the runs' own wall times; {c['runs_now']} of them ({c['core_s_now']:.0f} core-s) run by "
            "this "
            f"call, the rest taken from the store; this call took {c['elapsed_s']:.0f} s on "
            + (f"{c['workers']} local worker(s)" if c["workers"] != "dask" else "a Dask cluster")
            + ".",
            "",
        ]
    return "\n".join(L)


def _gain_line(rep: dict) -> str:
    """The added effects' out-of-sample gains against their standard errors (``gain.py``)."""
    g = rep.get("out_of_sample_gain")
    if g is None:
        return ""
    ex = rep["gain_exceeds_seed_spread"]
    if not g:
        return " No effect added: no gain (gain beyond its standard error: rebound no, range no)."
    parts = [
        f"{e['effect']} (step {e['step']}, {e['basis']}): rebound {e['rebound_pp']['gain']:+.3f} +- "
        f"{e['rebound_pp']['gain_se']:.3f}, range {e['range_mm']['gain']:+.3f} +- "
        f"{e['range_mm']['gain_se']:.3f}"
        for e in g
    ]
    return (
        " Out-of-sample gain over the null model in sigma, paired over the groups: "
        + "; ".join(parts)
        + f"; beyond its standard error: rebound {_yes_no(ex['rebound_pp'])}, "
        f"range {_yes_no(ex['range_mm'])}."
    )


def _yes_no(v) -> str:
    return "n/a" if v is None else ("yes" if v else "no")


def _signature_tables(rep: dict) -> list[str]:
    """Per group: the base residual and each ranked candidate's signature (with - without, same
    seeds), one table for the rebound [pp] and one for the range [mm]."""
    cols = [
        (c["step"], c["name"], s, e)
        for c in rep["candidates"]
        for s, d in c.get("signature", {}).items()
        for e in d.get("ends", [d])
    ]
    if not cols:
        return []
    L = []
    for out, unit, fmt in (("rebound_pp", "pp", "{:+.2f}"), ("range_mm", "mm", "{:+.0f}")):
        L += [
            "",
            f"Signatures, {out.split('_')[0]} [{unit}]: the change of each group's output with the "
            "candidate at "
            "the setting shown (against runs at the fit with the same seeds), beside the base residual "
            "(measured - model):",
            "",
            "| group | design | residual | "
            + " | ".join(
                f"{n} {st}={d['value']:g}" + (f" (step {k})" if k > 1 else "") for k, n, st, d in cols
            )
            + " |",
            "|---|---|---|" + "---|" * len(cols),
        ]
        for g in rep["groups"]:
            k = str(g["group"])
            res = rep["base_residuals"][g["group"]][out]
            design = f"{g['aggregate_mm']:g} mm, {g['spray_distance_m']:g} m, {g['contraction_angle_deg']:g}°"
            L.append(
                f"| {k} | {design} | {fmt.format(res)} | "
                + " | ".join(fmt.format(d["per_group"][k][out]) for *_, d in cols)
                + " |"
            )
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
                ax.errorbar(
                    np.array(x) + (0.01 * np.ptp(x) if lab == "final" else 0),
                    y,
                    yerr=e,
                    fmt="o",
                    capsize=2,
                    label=f"{lab} model",
                )
            ax.axhline(0, color="k", lw=0.8)
            ax.set_xlabel(f)
            ax.set_ylabel(f"residual {name} (measured - model)")
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(
        f"Residuals vs design factors; effects added: {', '.join(rep['selected_effects']) or 'none'} "
        f"(verdict: {rep['verdict']}); bars: 95 % CI of the model value"
        + (f" (from the {rep['seed_spread_source']})" if rep.get("seed_spread_source") else ""),
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(out_dir / "residuals.png", dpi=100)
    plt.close(fig)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    gi = np.arange(len(groups))
    for ax, (key, name, _) in zip(axes, OUTPUTS):
        ax.set_title(f"{name}: bars 95 % CI of the model value", fontsize=9)
        ax.bar(gi - 0.27, [g[key] for g in groups], 0.27, label="measured")
        for k, (lab, r_) in enumerate((("before", base_rep), ("after", final_rep))):
            ax.bar(
                gi + 0.27 * k,
                [row[key] for row in r_["groups"]],
                0.27,
                yerr=[err(row, key, name) for row in r_["groups"]],
                capsize=2,
                label=f"model {lab}",
            )
        ax.set_xticks(gi, [str(g["group"]) for g in groups])
        ax.set_xlabel("group")
        ax.set_ylabel(key)
        ax.grid(alpha=0.3, axis="y")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out_dir / "before_after.png", dpi=100)
    plt.close(fig)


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
