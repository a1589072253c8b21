"""``shotcrete run`` (one setting over N seeds) and ``shotcrete field-test`` (the 8 field groups)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from .common import base_config, dask_client, params_label, plus_minus, preset_name, publish, say_params


def cmd_run(args) -> int:
    """One spray setting, N seeds: DIR/summary.json, DIR/settings.json, DIR/runs/*.json."""
    import os

    from ..batch.replicates import run_seeds, summarize

    if args.scene not in ("spray",):
        from ..errors import SettingError

        raise SettingError("SCENE", args.scene, "spray")
    if args.resume:  # continue a killed run with its stored settings (output/cli.py)
        from .output import apply_resume

        apply_resume(args)
    if args.seeds < 1:
        from ..errors import SettingError

        raise SettingError("--seeds", args.seeds, "an integer >= 1")
    cfg = getattr(args, "resume_cfg", None)  # set by --resume
    if cfg is None:
        cfg = base_config(args)
    out = args.out or os.path.join("outputs", "run")
    from .output import run_options, stored

    output = run_options(args, out)
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "settings.json"), "w") as f:
        json.dump(
            cfg.as_dict()
            | {"preset": "quick" if args.quick else "default", "seeds": args.seeds, "params": args.params}
            | {"frames": bool(args.frames), "trace": bool(args.trace)}
            | stored(output),
            f,
            indent=1,
        )
    print(
        f"shotcrete run: {args.seeds} seed(s), aggregate {cfg.aggregate_mm} mm ({cfg.aggregate_size_is}), "
        f"distance {cfg.spray_distance_m} m, contraction {cfg.contraction_angle_deg} deg -> {out}",
        file=sys.stderr,
        flush=True,
    )
    say_params(args)
    runs = run_seeds(
        cfg,
        args.seeds,
        out,
        workers=args.workers,
        arch=args.arch,
        log=lambda m: print(m, file=sys.stderr, flush=True),
        frames=args.frames,
        output=output,
        trace=args.trace,
    )
    if args.trace:
        from ..output.trace import plot_traces

        csvs = sorted(Path(out, "trace").glob("seed_*.csv"))
        if csvs:
            print(
                f"figures over time: {plot_traces(csvs, Path(out, 'trace.png'))} (CSVs in "
                f"{Path(out, 'trace')})",
                file=sys.stderr,
                flush=True,
            )
    summ = summarize(runs, cfg) | {"parameters": params_label(args)}
    curves = {r["seed"]: r["continuous"]["rebound_curve"] for r in runs if r.get("continuous")}
    if curves:  # continuous spraying: rebound and layer against the sprayed mass
        from ..output.trace import plot_rebound_curves

        png = plot_rebound_curves(curves, Path(out, "rebound_curve.png"))
        print(f"rebound against sprayed mass: {png}", file=sys.stderr, flush=True)
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump(summ, f, indent=1)
    print(
        f"rebound {plus_minus(summ['rebound_pct'], summ['rebound_pct_ci95'])} %  "
        f"spray range {plus_minus(summ['spray_range_mm'], summ['spray_range_mm_ci95'], '.0f')} mm  "
        f"({summ['seeds']} seeds, 95 % CI)  -> {os.path.join(out, 'summary.json')}",
        file=args.out_stream,
    )
    publish(
        args,
        f"run-{preset_name(args)}",
        _run_markdown(cfg, summ),
        [Path(out, "frames", "final.png"), Path(out, "trace.png"), Path(out, "rebound_curve.png")],
    )
    if summ.get("exit_speed_p50_m_s") is not None:
        e = {k: summ[f"exit_{k}"] for k in ("speed_p10_m_s", "speed_p50_m_s", "speed_p90_m_s")}
        print(
            f"  the jet at the outlet (by mass, mean over seeds): speed {e['speed_p50_m_s']:.1f} m/s median "
            f"({e['speed_p10_m_s']:.1f}-{e['speed_p90_m_s']:.1f}, 10th-90th percentile; launched at "
            f"{cfg.speed_m_s:g}), divergence {summ['exit_divergence_p50_deg']:.1f} deg median, "
            f"{summ['exit_divergence_p90_deg']:.1f} deg 90th percentile",
            file=sys.stderr,
            flush=True,
        )
    if summ.get("height_axis_mm") is not None:
        from ..shotcrete.feed import CENTRAL_RADIUS_M

        print(
            f"  the deposit on the spot (within {1e3 * CENTRAL_RADIUS_M:.0f} mm of the axis, "
            f"mean over seeds): layer "
            f"{summ['layer_axis_mm']:.0f} mm at the mix's bulk density, "
            f"height {summ['height_axis_mm']:.0f} mm, "
            f"solid fraction {summ['solid_fraction_axis']:.2f} (the mix in place: {1 - cfg.porosity:.2f})",
            file=sys.stderr,
            flush=True,
        )
    from ..shotcrete.feed import fell_off

    for r in summ["per_seed"]:
        if fell_off(r):
            print(
                f"  seed {r['seed']}: the deposit fell off the wall: it held {r['peak_stuck_kg']:.3f} kg "
                f"at its most and lost {r['fell_off_kg']:.3f} kg of it by the end (counted as rebound)",
                file=sys.stderr,
                flush=True,
            )
    if summ["in_nozzle_kg"] > 0 or summ["late_kg"] > 0:
        print(
            f"  not in the sprayed mass (mean a run): {summ['in_nozzle_kg']:.4f} kg never left the nozzle, "
            f"{summ['late_kg']:.4f} kg still flying slowly towards the wall at the end (late)",
            file=sys.stderr,
            flush=True,
        )
    return 0


def cmd_field_test(args) -> int:
    """The 8 field groups: DIR/field_test.csv and DIR/field_test.png."""
    import os

    from ..batch.field import run_field_test
    from ..errors import SettingError

    if args.seeds < 1:
        raise SettingError("--seeds", args.seeds, "an integer >= 1")
    base = base_config(args)
    out = args.out or os.path.join("outputs", "field_test")
    os.makedirs(out, exist_ok=True)
    print(
        f"shotcrete field-test: {args.data or 'the 8 field groups'} x {args.seeds} seed(s), preset "
        f"{'quick' if args.quick else 'default'}"
        f" -> {out}",
        file=sys.stderr,
        flush=True,
    )
    say_params(args)
    rows = run_field_test(
        base,
        args.seeds,
        out,
        workers=args.workers,
        arch=args.arch,
        log=lambda m: print(m, file=sys.stderr, flush=True),
        dask=dask_client(args),
        data=args.data,
        target_ci95_pp=args.target_ci95,
        max_seeds=args.max_seeds,
    )
    print(
        f"{'group':>5} {'agg mm':>6} {'dist m':>6} {'angle':>5} | {'rebound %':>16} {'field':>6} "
        f"{'paper':>6} |"
        f" {'range mm':>14} {'field':>6} {'paper':>6}",
        file=args.out_stream,
    )
    for r in rows:
        print(
            f"{r['group']:5d} {r['aggregate_mm']:6g} {r['spray_distance_m']:6g} "
            f"{r['contraction_angle_deg']:5g} | "
            f"{plus_minus(r['rebound_pct'], r['rebound_pct_ci95'], '7.2f'):>16} "
            f"{r['measured_rebound_pct']:6.2f} "
            f"{r['paper_rebound_pct']:6.2f} | "
            f"{plus_minus(r['spray_range_mm'], r['spray_range_mm_ci95'], '6.0f'):>14} "
            f"{r['measured_spray_range_mm']:6.0f} {r['paper_spray_range_mm']:6.0f}",
            file=args.out_stream,
        )
    fell = [r for r in rows if r.get("seeds_fell_off")]
    if fell:
        print(
            "the deposit fell off the wall (counted as rebound) in group(s) "
            + ", ".join(f"{r['group']} ({r['seeds_fell_off']} of {r['seeds']} seeds)" for r in fell),
            file=args.out_stream,
        )
    if args.target_ci95 is not None:
        print(
            f"seeds per group for a rebound ci95 of {args.target_ci95:g} pp (at most {args.max_seeds}): "
            + ", ".join(f"{r['group']}: {r['seeds']}" for r in rows),
            file=args.out_stream,
        )
    print(
        f"written: {os.path.join(out, 'field_test.csv')}, {os.path.join(out, 'field_test.png')}",
        file=args.out_stream,
    )
    publish(
        args,
        f"field-test-{preset_name(args)}",
        _field_markdown(rows, args.seeds),
        [Path(out, "field_test.png")],
    )
    return 0


def _run_markdown(cfg, summ: dict) -> str:
    """A run's figures as the dated report's body."""
    from ..shotcrete.settings import SprayConfig

    changed = {k: v for k, v in cfg.as_dict().items() if SprayConfig().as_dict().get(k) != v}
    lines = [
        "Settings changed from the defaults: "
        f"{', '.join(f'`{k}={v}`' for k, v in changed.items()) or 'none'}.",
        "",
        "| figure | mean +- 95 % CI |",
        "|---|---|",
    ]
    for key, fmt in (
        ("rebound_pct", ".2f"),
        ("spray_range_mm", ".0f"),
        ("rebound_mortar_pct", ".2f"),
        ("rebound_aggregate_pct", ".2f"),
        ("mass_sprayed_kg", ".4f"),
        ("rebound_first_batch_pct", ".2f"),
        ("rebound_later_half_pct", ".2f"),
        ("layer_axis_mm", ".1f"),
        ("height_axis_mm", ".1f"),
        ("solid_fraction_axis", ".3f"),
        ("fell_off_kg", ".3f"),
    ):
        if summ.get(key) is not None:  # the last six: continuous spraying only
            lines.append(f"| `{key}` | {plus_minus(summ[key], summ[key + '_ci95'], fmt)} |")
    lines += [
        "",
        f"{summ['seeds']} seeds, {summ['particles']} particles a run, "
        f"{summ['wall_time_per_run_s']:.0f} s a run on one core.",
        "",
        "| seed | rebound % | range mm | steps | simulated s | stop | wall s |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in summ["per_seed"]:
        lines.append(
            f"| {r['seed']} | {r['rebound_pct']:.2f} | {r['spray_range_mm']:.0f} | {r['steps']} | "
            f"{r['simulated_s']:.4f} | {r['stop_reason']} | {r['wall_time_s']:.0f} |"
        )
    return "\n".join(lines)


def _field_markdown(rows: list[dict], seeds: int) -> str:
    """The field test's table as the dated report's body."""
    per = len({r["seeds"] for r in rows}) > 1
    lines = [
        ("each group's seeds in the table" if per else f"{seeds} seed(s) a group")
        + "; mean +- 95 % CI half-width over seeds.",
        "",
        "| group | aggregate mm | distance m | angle deg | rebound % | field | paper | range mm | field | "
        "paper | seeds | fell off |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['group']} | {r['aggregate_mm']:g} | {r['spray_distance_m']:g} | "
            f"{r['contraction_angle_deg']:g} | "
            f"{plus_minus(r['rebound_pct'], r['rebound_pct_ci95'])} | {r['measured_rebound_pct']:.2f} | "
            f"{r['paper_rebound_pct']:.2f} | "
            f"{plus_minus(r['spray_range_mm'], r['spray_range_mm_ci95'], '.0f')} | "
            f"{r['measured_spray_range_mm']:.0f} | {r['paper_spray_range_mm']:.0f} | {r['seeds']} | "
            f"{r.get('seeds_fell_off', 0)} |"
        )
    lines += [
        "",
        "fell off: the seeds whose deposit lost more than a tenth of the most the wall held (it counts as "
        "rebound, as on site).",
    ]
    return "\n".join(lines)
