"""``shotcrete calibrate`` (fit to measured data) and ``shotcrete sweep`` (the paper's Tables 7 and 8)."""

from __future__ import annotations

import sys
from pathlib import Path

from .common import base_config, dask_client, fit_params, log, preset_name, publish, say_params


def cmd_calibrate(args) -> int:
    """Fit the model to measured data: DIR/report.json, report.md, fitted.toml, trials.csv."""
    import os

    from ..batch.field import read_groups
    from ..calibration.calibrate import calibrate
    from ..errors import SettingError

    groups = read_groups(args.data)
    params = fit_params(args)
    points = args.points or (len(params) + 3 if args.quick else 4 * len(params) + 4)
    seeds = args.seeds or 1
    check = args.check_seeds or (2 if args.quick else 3)
    for name, v in (("--seeds", seeds), ("--check-seeds", check)):
        if v < 1:
            raise SettingError(name, v, "an integer >= 1")
    if check < 2:
        print("shotcrete calibrate: --check-seeds 1 gives no confidence interval", file=sys.stderr)
    base = base_config(args)
    say_params(args)
    out = args.out or os.path.join("outputs", "calibrate")
    dask = dask_client(args)
    rep = calibrate(
        groups,
        base,
        out,
        params=params,
        points=points,
        seeds=seeds,
        check_seeds=check,
        weights=(args.weight_rebound, args.weight_range),
        workers=args.workers,
        dask=dask,
        arch=args.arch,
        log=log,
        store=args.store,
        fit_only=args.fit_only,
        refine=args.refine,
        emulator=args.emulator,
    )
    o = args.out_stream
    print(f"fitted: {', '.join(f'{k} = {v:.4g}' for k, v in rep['fitted'].items())}", file=o)
    if args.fit_only:
        print(
            f"leave-one-group-out MAE: rebound {rep['loo_mae_rebound_pp']:.2f} pp, range "
            f"{rep['loo_mae_range_mm']:.1f} mm;"
            " the surrogates' in-sample MAE (no check runs): rebound "
            f"{rep['surrogate_in_sample_mae_rebound_pp']:.2f} pp,"
            f" range {rep['surrogate_in_sample_mae_range_mm']:.1f} mm",
            file=o,
        )
        print(f"written: {os.path.join(out, 'fit.json')}, fitted.toml, trials.csv", file=o)
        return 0
    print(
        f"in-sample MAE: rebound {rep['in_sample_mae_rebound_pp']:.2f} pp, range "
        f"{rep['in_sample_mae_range_mm']:.1f} mm;"
        f" leave-one-group-out: rebound {rep['loo_mae_rebound_pp']:.2f} pp, range "
        f"{rep['loo_mae_range_mm']:.1f} mm",
        file=o,
    )
    rg = rep["regression"]
    print(
        f"linear regression leave-one-group-out: rebound {rg['loo_rebound_pp']:.2f} pp, range "
        f"{rg['loo_range_mm']:.1f} mm"
        + (
            f"; paper in sample: {rep['paper']['in_sample_rebound_pp']:.2f} pp, "
            f"{rep['paper']['in_sample_range_mm']:.1f} mm"
            if rep["paper"]
            else ""
        ),
        file=o,
    )
    for h in rep["refine_history"] if len(rep["refine_history"]) > 1 else []:
        print(
            f"  round {h['round']} ({h['trials']} trials): "
            + ", ".join(f"{k} = {v:.4g}" for k, v in h["fitted"].items())
            + f"; in sample {h['in_sample_mae_rebound_pp']:.2f} pp / {h['in_sample_mae_range_mm']:.1f} mm,"
            f" leave-one-group-out {h['loo_mae_rebound_pp']:.2f} pp / {h['loo_mae_range_mm']:.1f} mm",
            file=o,
        )
    print(
        f"written: {os.path.join(out, 'report.json')}, report.md, fitted.toml, trials.csv, calibration.png",
        file=o,
    )
    publish(
        args,
        f"calibrate-{preset_name(args)}",
        Path(out, "report.md").read_text(),
        [Path(out, "calibration.png")],
    )
    return 0


def cmd_sweep(args) -> int:
    """The paper's Table 7 / Table 8 studies: DIR/sweep_<study>.csv, .json, .md, .png."""
    import os

    from ..batch.sweep import CLASSES, run_sweep

    base = base_config(args)
    say_params(args)
    out = args.out or os.path.join("outputs", f"sweep_{args.study}")
    classes = [c.strip() for c in args.classes.split(",")] if args.classes else list(CLASSES)
    for c in classes:
        base.with_settings({"aggregate_mm": c})
    values = [float(v) for v in args.values.split(",")] if args.values else None
    dask = dask_client(args)
    summ = run_sweep(
        args.study,
        base,
        out,
        seeds=args.seeds,
        classes=classes,
        values=values,
        workers=args.workers,
        dask=dask,
        arch=args.arch,
        log=log,
        store=args.store,
    )
    o = args.out_stream
    unit = "m" if args.study == "distance" else "deg"
    for cls, b in summ["best"].items():
        extra = ""
        if "shape" in b:
            sh = b["shape"]
            extra = (
                f"; U-shaped: {'yes' if sh['u_shaped'] else 'no'} (curvature {sh['curvature']:.3g}, 95 % CI "
                f"{sh['curvature_ci95'][0]:.3g} .. {sh['curvature_ci95'][1]:.3g}, vertex {sh['vertex']:.2f} "
                f"{unit})"
            )
        print(
            f"{cls:>6} mm: best {b['best']:g} {unit} (rebound {b['rebound_pct']:.2f} % +- "
            f"{b['rebound_pct_ci95']:.2f}; "
            f"not distinguishable: {', '.join(f'{v:g}' for v in b['not_distinguishable_from_best'])}); "
            f"paper {'/'.join(f'{v:g}' for v in b['paper_best'] or [])}"
            + ("" if b["decided"] else " (undecided: every setting within the spread)")
            + f"; slope seed by seed {b['paired_trend']['slope']:+.3g} +- "
            f"{b['paired_trend']['slope_ci95']:.3g} %/{unit}" + f"{extra}",
            file=o,
        )
    print(f"written: {os.path.join(out, 'sweep_' + args.study + '.csv')}, .json, .md, .png", file=o)
    stem = Path(out, f"sweep_{args.study}")
    publish(
        args,
        f"sweep-{args.study}-{preset_name(args)}",
        stem.with_suffix(".md").read_text(),
        [stem.with_suffix(".png")],
    )
    return 0
