"""The ``shotcrete`` command.

Subcommands:
    verify [NAME ...] [--json]   run the physics verification cases (closed forms, invariants)
    run [spray] --set k=v --seeds N --out DIR [--quick]   spray one setting over N seeds
    field-test --seeds N --out DIR [--quick]             the paper's 8 field groups
    run ... --vtu --view --resume DIR; render RUN_DIR --movie   output (output/cli.py)
    calibrate --data CSV --out DIR [--quick] [--dask ADDRESS]   fit to measured data (report.json)
    sweep distance|angle --out DIR [--params fitted.toml]      the paper's Tables 7 and 8
    loop --data CSV --out DIR [--quick]                  residual -> missing effect -> before/after
    synth --effect NAME --set k=v --noise PP --out CSV   synthetic data with an undeclared effect
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


def _add_runtime(p: argparse.ArgumentParser) -> None:
    p.add_argument("--arch", default="cpu", choices=["cpu", "cuda", "gpu", "vulkan"],
                   help="Taichi backend (default cpu)")
    p.add_argument("--threads", type=int, default=None, help="CPU threads (default: all cores)")
    p.add_argument("--precision", default="f64", choices=["f32", "f64"], help="real type (default f64)")


def _init(args) -> None:
    from .. import runtime

    runtime.init(arch=args.arch, precision=args.precision, threads=args.threads)


def cmd_verify(args) -> int:
    from ..verification import check_names, run_cases

    names = check_names(args.names)
    _init(args)
    results = []
    if not args.json:
        print(f"{'case':18s} {'measured':>14s} {'expected':>14s} {'rel_error':>10s} {'tolerance':>10s}  result")
    for n in names:
        t0 = time.perf_counter()
        r = run_cases([n])[0]
        results.append(r)
        if not args.json:
            print(f"{r.name:18s} {r.measured:14.7g} {r.expected:14.7g} {r.rel_error:10.3g} "
                  f"{r.tolerance:10.3g}  {'pass' if r.passed else 'FAIL'}   ({time.perf_counter() - t0:.1f} s)",
                  flush=True)
    if args.json:
        keys = ("name", "measured", "expected", "rel_error", "tolerance", "passed")
        print(json.dumps([{k: r.as_dict()[k] for k in keys} | {"description": r.description}
                          for r in results], indent=1), file=args.out)
    else:
        failed = [r.name for r in results if not r.passed]
        print(f"{len(results) - len(failed)} passed, {len(failed)} failed")
    return 0 if all(r.passed for r in results) else 1


def _parse_sets(items: list[str]) -> dict:
    from ..errors import SettingError

    out = {}
    for it in items or []:
        if "=" not in it:
            raise SettingError("--set", it, "key=value, e.g. spray_distance_m=0.8")
        k, v = it.split("=", 1)
        out[k.strip()] = v.strip()
    return out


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
        cfg = _base_config(args)
    out = args.out or os.path.join("outputs", "run")
    from .output import run_options, stored

    output = run_options(args, out)
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "settings.json"), "w") as f:
        json.dump(cfg.as_dict() | {"preset": "quick" if args.quick else "default", "seeds": args.seeds}
                  | stored(output), f, indent=1)
    print(f"shotcrete run: {args.seeds} seed(s), aggregate {cfg.aggregate_mm} mm ({cfg.aggregate_size_is}), "
          f"distance {cfg.spray_distance_m} m, contraction {cfg.contraction_angle_deg} deg -> {out}",
          file=sys.stderr, flush=True)
    runs = run_seeds(cfg, args.seeds, out, workers=args.workers, arch=args.arch,
                     log=lambda m: print(m, file=sys.stderr, flush=True), frames=args.frames, output=output,
                     trace=args.trace)
    if args.trace:
        from ..output.trace import plot_traces

        csvs = sorted(Path(out, "trace").glob("seed_*.csv"))
        if csvs:
            print(f"figures over time: {plot_traces(csvs, Path(out, 'trace.png'))} (CSVs in {Path(out, 'trace')})",
                  file=sys.stderr, flush=True)
    summ = summarize(runs, cfg)
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump(summ, f, indent=1)
    print(f"rebound {summ['rebound_pct']:.2f} % +- {summ['rebound_pct_ci95']:.2f}  "
          f"spray range {summ['spray_range_mm']:.0f} mm +- {summ['spray_range_mm_ci95']:.0f}  "
          f"({summ['seeds']} seeds, 95 % CI)  -> {os.path.join(out, 'summary.json')}", file=args.out_stream)
    if summ["in_nozzle_kg"] > 0 or summ["late_kg"] > 0:
        print(f"  not in the sprayed mass (mean a run): {summ['in_nozzle_kg']:.4f} kg never left the nozzle, "
              f"{summ['late_kg']:.4f} kg still flying slowly towards the wall at the end (late)",
              file=sys.stderr, flush=True)
    return 0


def cmd_field_test(args) -> int:
    """The 8 field groups: DIR/field_test.csv and DIR/field_test.png."""
    import os

    from ..errors import SettingError
    from ..batch.field import run_field_test

    if args.seeds < 1:
        raise SettingError("--seeds", args.seeds, "an integer >= 1")
    base = _base_config(args)
    out = args.out or os.path.join("outputs", "field_test")
    os.makedirs(out, exist_ok=True)
    print(f"shotcrete field-test: {args.data or 'the 8 field groups'} x {args.seeds} seed(s), preset {'quick' if args.quick else 'default'}"
          f" -> {out}", file=sys.stderr, flush=True)
    rows = run_field_test(base, args.seeds, out, workers=args.workers, arch=args.arch,
                          log=lambda m: print(m, file=sys.stderr, flush=True), dask=_dask(args), data=args.data)
    print(f"{'group':>5} {'agg mm':>6} {'dist m':>6} {'angle':>5} | {'rebound %':>16} {'field':>6} {'paper':>6} |"
          f" {'range mm':>14} {'field':>6} {'paper':>6}", file=args.out_stream)
    for r in rows:
        print(f"{r['group']:5d} {r['aggregate_mm']:6g} {r['spray_distance_m']:6g} {r['contraction_angle_deg']:5g} | "
              f"{r['rebound_pct']:7.2f} +- {r['rebound_pct_ci95']:5.2f} {r['measured_rebound_pct']:6.2f} "
              f"{r['paper_rebound_pct']:6.2f} | {r['spray_range_mm']:6.0f} +- {r['spray_range_mm_ci95']:4.0f} "
              f"{r['measured_spray_range_mm']:6.0f} {r['paper_spray_range_mm']:6.0f}", file=args.out_stream)
    print(f"written: {os.path.join(out, 'field_test.csv')}, {os.path.join(out, 'field_test.png')}",
          file=args.out_stream)
    return 0


def _base_config(args):
    """The preset, then ``--params FILE`` (a calibration's fitted.toml), then ``--set``."""
    return _preset_with_params(args).with_settings(_parse_sets(args.set))


def _fit_params(args) -> list:
    """``--param`` specs (each setting once), or the calibration's default parameters."""
    from ..errors import SettingError
    from ..calibration.calibrate import DEFAULT_PARAMS, parse_param

    params = [parse_param(t) for t in args.param] if args.param else list(DEFAULT_PARAMS)
    names = [p.name for p in params]
    if len(set(names)) != len(names):
        raise SettingError("--param", ", ".join(names), "each setting once")
    return params


def _base_points(args, params) -> int:
    """Design points of a base calibration run by ``loop`` and ``proof`` (the same design, so
    a proof tests the loop's own procedure and shares its stored runs)."""
    return args.points or (len(params) + 6 if args.quick else 4 * len(params) + 4)


def _preset_with_params(args):
    """The preset, then ``--params FILE`` ('calibrated-quick': the package's first fit)."""
    from ..shotcrete.settings import preset

    cfg = preset("quick" if args.quick else "default")
    if getattr(args, "params", None):
        from ..calibration.calibrate import read_params_file

        path = args.params
        if path == "calibrated-quick":
            from ..config import package_data

            path = package_data("calibrated_quick.toml")
        cfg = cfg.with_settings(read_params_file(path))
    return cfg


def _dask(args):
    addr = getattr(args, "dask", None)
    if not addr:
        return None
    from ..batch.executor import connect_dask

    client = connect_dask(addr)
    print(f"shotcrete: runs go to the Dask cluster at {client.scheduler.address} "
          f"({len(client.scheduler_info().get('workers', {}))} worker(s))", file=sys.stderr, flush=True)
    return client


def _log(m: str) -> None:
    print(m, file=sys.stderr, flush=True)


def cmd_calibrate(args) -> int:
    """Fit the model to measured data: DIR/report.json, report.md, fitted.toml, trials.csv."""
    import os

    from ..errors import SettingError
    from ..calibration.calibrate import calibrate
    from ..batch.field import read_groups

    groups = read_groups(args.data)
    params = _fit_params(args)
    points = args.points or (len(params) + 3 if args.quick else 4 * len(params) + 4)
    seeds = args.seeds or 1
    check = args.check_seeds or (2 if args.quick else 3)
    for name, v in (("--seeds", seeds), ("--check-seeds", check)):
        if v < 1:
            raise SettingError(name, v, "an integer >= 1")
    if check < 2:
        print("shotcrete calibrate: --check-seeds 1 gives no confidence interval", file=sys.stderr)
    base = _base_config(args)
    out = args.out or os.path.join("outputs", "calibrate")
    dask = _dask(args)
    rep = calibrate(groups, base, out, params=params, points=points, seeds=seeds, check_seeds=check,
                    weights=(args.weight_rebound, args.weight_range), workers=args.workers, dask=dask,
                    arch=args.arch, log=_log, store=args.store, fit_only=args.fit_only, refine=args.refine)
    o = args.out_stream
    print(f"fitted: {', '.join(f'{k} = {v:.4g}' for k, v in rep['fitted'].items())}", file=o)
    if args.fit_only:
        print(f"leave-one-group-out MAE: rebound {rep['loo_mae_rebound_pp']:.2f} pp, range {rep['loo_mae_range_mm']:.1f} mm;"
              f" the surrogates' in-sample MAE (no check runs): rebound {rep['surrogate_in_sample_mae_rebound_pp']:.2f} pp,"
              f" range {rep['surrogate_in_sample_mae_range_mm']:.1f} mm", file=o)
        print(f"written: {os.path.join(out, 'fit.json')}, fitted.toml, trials.csv", file=o)
        return 0
    print(f"in-sample MAE: rebound {rep['in_sample_mae_rebound_pp']:.2f} pp, range {rep['in_sample_mae_range_mm']:.1f} mm;"
          f" leave-one-group-out: rebound {rep['loo_mae_rebound_pp']:.2f} pp, range {rep['loo_mae_range_mm']:.1f} mm",
          file=o)
    rg = rep["regression"]
    print(f"linear regression leave-one-group-out: rebound {rg['loo_rebound_pp']:.2f} pp, range {rg['loo_range_mm']:.1f} mm"
          + (f"; paper in sample: {rep['paper']['in_sample_rebound_pp']:.2f} pp, {rep['paper']['in_sample_range_mm']:.1f} mm"
             if rep["paper"] else ""), file=o)
    for h in rep["refine_history"] if len(rep["refine_history"]) > 1 else []:
        print(f"  round {h['round']} ({h['trials']} trials): "
              + ", ".join(f"{k} = {v:.4g}" for k, v in h["fitted"].items())
              + f"; in sample {h['in_sample_mae_rebound_pp']:.2f} pp / {h['in_sample_mae_range_mm']:.1f} mm,"
              f" leave-one-group-out {h['loo_mae_rebound_pp']:.2f} pp / {h['loo_mae_range_mm']:.1f} mm", file=o)
    print(f"written: {os.path.join(out, 'report.json')}, report.md, fitted.toml, trials.csv, calibration.png", file=o)
    return 0


def cmd_sweep(args) -> int:
    """The paper's Table 7 / Table 8 studies: DIR/sweep_<study>.csv, .json, .md, .png."""
    import os

    from ..batch.sweep import CLASSES, run_sweep

    base = _base_config(args)
    out = args.out or os.path.join("outputs", f"sweep_{args.study}")
    classes = [c.strip() for c in args.classes.split(",")] if args.classes else list(CLASSES)
    for c in classes:
        base.with_settings({"aggregate_mm": c})
    values = [float(v) for v in args.values.split(",")] if args.values else None
    dask = _dask(args)
    summ = run_sweep(args.study, base, out, seeds=args.seeds, classes=classes, values=values,
                     workers=args.workers, dask=dask, arch=args.arch, log=_log, store=args.store)
    o = args.out_stream
    unit = "m" if args.study == "distance" else "deg"
    for cls, b in summ["best"].items():
        extra = ""
        if "shape" in b:
            sh = b["shape"]
            extra = (f"; U-shaped: {'yes' if sh['u_shaped'] else 'no'} (curvature {sh['curvature']:.3g}, 95 % CI "
                     f"{sh['curvature_ci95'][0]:.3g} .. {sh['curvature_ci95'][1]:.3g}, vertex {sh['vertex']:.2f} {unit})")
        print(f"{cls:>6} mm: best {b['best']:g} {unit} (rebound {b['rebound_pct']:.2f} % +- {b['rebound_pct_ci95']:.2f}; "
              f"not distinguishable: {', '.join(f'{v:g}' for v in b['not_distinguishable_from_best'])}); "
              f"paper {'/'.join(f'{v:g}' for v in b['paper_best'] or [])}"
              + ("" if b["decided"] else " (undecided: every setting within the spread)")
              + f"; slope seed by seed {b['paired_trend']['slope']:+.3g} +- {b['paired_trend']['slope_ci95']:.3g} %/{unit}"
              + f"{extra}", file=o)
    print(f"written: {os.path.join(out, 'sweep_' + args.study + '.csv')}, .json, .md, .png", file=o)
    return 0


def _candidates(text: str | None) -> dict | None:
    """--candidates NAME[,NAME...]: the candidate effects a loop tries (None: all of them)."""
    from ..calibration.candidates import CANDIDATES
    from ..errors import SettingError
    from ..materials import did_you_mean

    if text is None:
        return None
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise SettingError("--candidates", text, "one or more of " + ", ".join(CANDIDATES))
    for n in names:
        if n not in CANDIDATES:
            raise SettingError("--candidates", n, "one of " + ", ".join(CANDIDATES), did_you_mean(n, CANDIDATES))
    return {n: CANDIDATES[n] for n in names}


def _added(args, candidates: dict | None) -> list[str]:
    """--add NAME[,NAME...]: effects the loop adds whatever the ranking says (checked before any run)."""
    from ..calibration.candidates import CANDIDATES
    from ..errors import SettingError
    from ..calibration.loop import check_added

    if args.add is None:
        return []
    names = [n.strip() for n in args.add.split(",") if n.strip()]
    if not names:
        raise SettingError("--add", args.add, "one or more candidate names, each once")
    return check_added(names, candidates if candidates is not None else CANDIDATES, not args.rank_only)


def cmd_loop(args) -> int:
    """Residual analysis: DIR/report.json, report.md, residuals.png, before_after.png."""
    import os

    from ..errors import SettingError
    from ..batch.field import read_groups
    from ..calibration.loop import run_loop

    groups = read_groups(args.data)
    params = _fit_params(args)
    try:
        msd = tuple(float(v) for v in args.measurement_sd.split(","))
        assert len(msd) == 2 and min(msd) >= 0
    except (ValueError, AssertionError):
        raise SettingError("--measurement-sd", args.measurement_sd, "PP,MM: two values >= 0, e.g. 0.3,3") from None
    if args.max_effects is not None and args.max_effects < 0:
        raise SettingError("--max-effects", args.max_effects, "an integer >= 0")
    candidates = _candidates(args.candidates)
    forced = _added(args, candidates)
    base = _base_config(args)
    out = args.out or os.path.join("outputs", "loop")
    points = _base_points(args, params)
    rep = run_loop(groups, base, out, params=params, points=points, seeds=args.seeds, candidates=candidates,
                   check_seeds=args.check_seeds or (2 if args.quick else 3),
                   max_effects=args.max_effects if args.max_effects is not None else (1 if args.quick else 2),
                   workers=args.workers, dask=_dask(args), arch=args.arch, log=_log, store=args.store,
                   measurement_sd=msd, signature_seeds=args.signature_seeds or (1 if args.quick else None),
                   recalibrate=not args.rank_only, prefetch=not args.no_prefetch, add=forced,
                   power_trials=args.power_trials)
    o = args.out_stream
    b, f = rep["base_error"], rep["final_error"]
    print(f"verdict: {rep['verdict']}; effects added: {', '.join(rep['selected_effects']) or 'none'}"
          + (f" (as asked: {', '.join(rep['forced'])})" if rep["forced"] else "")
          + (f"; traced to (not added): {', '.join(rep['traced_to'])}" if rep["traced_to"] else ""), file=o)
    for lab, e in (("base ", b), ("final", f)):
        print(f"{lab}: in sample {e['in_sample']['rebound_pp']:.2f} pp / {e['in_sample']['range_mm']:.1f} mm; "
              f"leave one group out {e['loo']['rebound_pp']:.2f} pp / {e['loo']['range_mm']:.1f} mm", file=o)
    print(f"written: {os.path.join(out, 'report.json')}, report.md, residuals.png, before_after.png", file=o)
    return 0


def cmd_synth(args) -> int:
    """Synthetic measured data from the simulator with an effect on (field-data schema)."""
    from ..errors import SettingError
    from ..batch.field import read_groups
    from ..calibration.loop import synthesize

    if args.seeds < 1:
        raise SettingError("--seeds", args.seeds, "an integer >= 1")
    design = read_groups(args.design, measured=False)
    base = _preset_with_params(args)
    sets = _parse_sets(args.set)
    base.with_settings(sets)  # every --set is a valid scene setting, before any run
    rows = synthesize(design, base, args.out, effect=args.effect, settings=sets, noise_pp=args.noise,
                      noise_range_mm=args.range_noise, seeds=args.seeds, workers=args.workers, dask=_dask(args),
                      arch=args.arch, log=_log)
    print(f"{len(rows)} design points written to {args.out}", file=args.out_stream)
    return 0


def cmd_proof(args) -> int:
    """Synthetic proof of the residual analysis: the confusion table (true effect vs traced)."""
    import os
    from pathlib import Path

    from ..errors import SettingError
    from ..batch.field import read_groups
    from ..calibration.loop import synthetic_proof

    groups = read_groups(args.data)
    params = _fit_params(args)
    try:
        seeds = tuple(int(v) for v in args.synth_seeds.split(","))
        assert seeds and min(seeds) >= 1
    except (ValueError, AssertionError):
        raise SettingError("--synth-seeds", args.synth_seeds, "seeds >= 1, comma separated, e.g. 1001,1002") from None
    if args.noise < 0:
        raise SettingError("--noise", args.noise, "a value >= 0 [pp]")
    if args.noise_draws < 1:
        raise SettingError("--noise-draws", args.noise_draws, "an integer >= 1")
    base = _base_config(args)
    out = args.out or os.path.join("outputs", "proof")
    points = _base_points(args, params)
    rep = synthetic_proof(groups, base, out, params=params, points=points,
                          check_seeds=args.check_seeds or (2 if args.quick else 3), signature_seeds=1,
                          synth_seeds=seeds, noise_pp=args.noise, noise_draws=args.noise_draws,
                          workers=args.workers, dask=_dask(args), arch=args.arch, log=_log, store=args.store)
    print(Path(out, "confusion.md").read_text(), file=args.out_stream)
    det = rep["detected_in_half_or_more"]
    print("detected in half the trials or more: " + ("; ".join(f"{k} at {', '.join(v)}" for k, v in det.items())
                                                      or "none"), file=args.out_stream)
    print(f"written: {os.path.join(out, 'confusion.csv')}, confusion.md, confusion.png, proof.json", file=args.out_stream)
    return 0


def _add_base_fit(p: argparse.ArgumentParser) -> None:
    """Options of the commands that calibrate a base model first (loop, proof)."""
    p.add_argument("--data", default=None, help="CSV in the field-test schema (default: the paper's Table 3)")
    p.add_argument("--param", action="append", metavar="NAME=LO:HI[:log|lin]", help="base parameters to fit")
    p.add_argument("--points", type=int, default=None, help="design points of the base calibration")
    p.add_argument("--store", default=None, help="folder of stored runs (default OUT/runs; share it with calibrate)")
    p.add_argument("--params", default=None, help="TOML [settings] applied to every run")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="change a scene setting for all runs")


def _add_batch(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=int, default=2, help="parallel runs in the local pool (default 2)")
    p.add_argument("--dask", default=None, metavar="ADDRESS",
                   help="run on an existing Dask cluster: scheduler address (tcp://host:8786) or scheduler file")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="shotcrete", description="DEM simulator of wet-mix shotcrete spraying")
    sub = p.add_subparsers(dest="command", required=True)
    v = sub.add_parser("verify", help="run the physics verification cases")
    v.add_argument("names", nargs="*", help="case names (default: all)")
    v.add_argument("--json", action="store_true", help="print a JSON list instead of a table")
    _add_runtime(v)
    v.set_defaults(func=cmd_verify)
    r = sub.add_parser("run", help="spray one setting over N seeds (rebound rate, spray range)")
    r.add_argument("scene", nargs="?", default="spray", help="scene (default spray)")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", help="change a scene setting (repeatable)")
    r.add_argument("--params", default=None,
                   help="TOML [settings] applied before --set: a calibration's fitted.toml, or 'calibrated-quick' "
                        "for the package's first calibration (quick preset)")
    r.add_argument("--seeds", type=int, default=3, help="replicates with different packings (default 3)")
    r.add_argument("--out", default=None, help="output folder (default outputs/run)")
    r.add_argument("--quick", action="store_true", help="small batch preset for tests and first tries")
    r.add_argument("--workers", type=int, default=2, help="parallel runs in the local pool (default 2)")
    r.add_argument("--frames", action="store_true", help="draw side/front views of seed 1 into OUT/frames")
    r.add_argument("--trace", action="store_true",
                   help="write each seed's figures over time (rebound, range, deposit speeds at every stuck "
                        "check) to OUT/trace/seed_K.csv and draw OUT/trace.png")
    from .output import add_render_parser, add_run_options

    add_run_options(r)
    _add_runtime(r)
    r.set_defaults(func=cmd_run)
    add_render_parser(sub)
    ft = sub.add_parser("field-test", help="run the paper's 8 field-test groups (Table 3)")
    ft.add_argument("--seeds", type=int, default=3, help="replicates per group (default 3)")
    ft.add_argument("--out", default=None, help="output folder (default outputs/field_test)")
    ft.add_argument("--quick", action="store_true", help="small batch preset")
    ft.add_argument("--set", action="append", metavar="KEY=VALUE", help="change a scene setting for all groups")
    ft.add_argument("--data", default=None, help="CSV of groups in the field-test schema (default: Table 3)")
    ft.add_argument("--params", default=None, help="calibrated settings, e.g. outputs/calibrate/fitted.toml")
    _add_batch(ft)
    _add_runtime(ft)
    ft.set_defaults(func=cmd_field_test)
    ca = sub.add_parser("calibrate", help="fit model parameters to measured field data (with leave-one-group-out)")
    ca.add_argument("--data", default=None, help="CSV in the field-test schema (default: the paper's Table 3)")
    ca.add_argument("--out", default=None, help="output folder (default outputs/calibrate)")
    ca.add_argument("--quick", action="store_true", help="quick preset and a small design (minutes)")
    ca.add_argument("--param", action="append", metavar="NAME=LO:HI[:log|lin]",
                    help="a parameter to fit (repeatable; default bond_strength_scale=3:1000, friction_scale=0.3:3)")
    ca.add_argument("--points", type=int, default=None, help="design points (default 4 x parameters + 4; quick: + 3)")
    ca.add_argument("--seeds", type=int, default=None, help="seeds per design point and group (default 1)")
    ca.add_argument("--check-seeds", type=int, default=None, help="seeds of the check at the fit (default 3; quick 2)")
    ca.add_argument("--weight-rebound", type=float, default=1.0, help="weight of (rebound error / 1 pp)^2")
    ca.add_argument("--weight-range", type=float, default=1.0, help="weight of (range error / 10 mm)^2")
    ca.add_argument("--params", default=None, help="TOML [settings] applied before the fit")
    ca.add_argument("--set", action="append", metavar="KEY=VALUE", help="change a scene setting for all runs")
    ca.add_argument("--fit-only", action="store_true", help="stop after the fit from the design runs "
                    "(OUT/fit.json: leave-one-group-out figures; no check runs)")
    ca.add_argument("--refine", type=int, default=0, help="rounds of sequential design: the fit joins the design "
                    "and is fitted again (each round one check run per group and check seed; default 0)")
    ca.add_argument("--store", default=None, help="folder of stored runs (default OUT/runs; share it with loop, "
                                                  "or between fits of different designs)")
    _add_batch(ca)
    _add_runtime(ca)
    ca.set_defaults(func=cmd_calibrate)
    sw = sub.add_parser("sweep", help="the paper's spray-distance (Table 7) or contraction-angle (Table 8) study")
    sw.add_argument("study", choices=["distance", "angle"], help="which study")
    sw.add_argument("--out", default=None, help="output folder (default outputs/sweep_<study>)")
    sw.add_argument("--quick", action="store_true", help="small batch preset")
    sw.add_argument("--seeds", type=int, default=3, help="replicates per point (default 3)")
    sw.add_argument("--params", default=None, help="calibrated settings, e.g. outputs/calibrate/fitted.toml")
    sw.add_argument("--classes", default=None, help="aggregate classes, comma separated (default 5-11,11-17,17-25)")
    sw.add_argument("--values", default=None, help="the swept values, comma separated (default the paper's)")
    sw.add_argument("--set", action="append", metavar="KEY=VALUE", help="change a scene setting for all runs")
    sw.add_argument("--store", default=None, help="folder of stored runs (default OUT/runs; share it with "
                    "calibrate and loop)")
    _add_batch(sw)
    _add_runtime(sw)
    sw.set_defaults(func=cmd_sweep)
    lp = sub.add_parser("loop", help="residual analysis: trace the misfit to a missing effect, add it, report")
    _add_base_fit(lp)
    lp.add_argument("--out", default=None, help="output folder (default outputs/loop)")
    lp.add_argument("--quick", action="store_true", help="quick preset, small designs, at most one effect")
    lp.add_argument("--seeds", type=int, default=1, help="seeds per design point (default 1)")
    lp.add_argument("--check-seeds", type=int, default=None, help="seeds of the checks and signatures (3; quick 2)")
    lp.add_argument("--rank-only", action="store_true",
                    help="stop after ranking the candidates (no recalibration with the best one)")
    lp.add_argument("--add", default=None, metavar="NAME[,NAME...]",
                    help="add these candidate effects in this order and recalibrate with each, whatever the "
                         "structure test and the ranking say (both still reported; report.json 'forced')")
    lp.add_argument("--no-prefetch", action="store_true",
                    help="run a step's signature runs only after its check runs found structure beyond noise "
                         "(default: in one batch with them, so no worker idles)")
    lp.add_argument("--signature-seeds", type=int, default=None,
                    help="seeds of each candidate's signature runs and their pairs without it, after the check "
                         "runs' seeds (default as many as check seeds; quick 1)")
    lp.add_argument("--max-effects", type=int, default=None, help="effects to add at most (default 2; quick 1)")
    lp.add_argument("--candidates", default=None, metavar="NAME[,NAME...]",
                    help="candidate effects to try (default all: air_jet, cushion, itz, bond_on_impact, "
                         "rolling_resistance, angle_coupling); each costs its signature runs")
    lp.add_argument("--power-trials", type=int, default=0, metavar="N",
                    help="after the first ranking, estimate how strong each candidate must be to be found, from N "
                         "synthetic residuals per case on the measured signatures and seed spread (no new runs; "
                         "DIR/power.md; default 0: off)")
    lp.add_argument("--measurement-sd", default="0.3,3", metavar="PP,MM",
                    help="assumed sd of a measured rebound [pp] and range [mm] (default 0.3,3)")
    _add_batch(lp)
    _add_runtime(lp)
    lp.set_defaults(func=cmd_loop)
    sy = sub.add_parser("synth", help="synthetic 'measured' data from the simulator with an effect switched on")
    sy.add_argument("--effect", default="none", help="a candidate effect (air_jet, cushion, itz, "
                                                     "rolling_resistance, angle_coupling) or none")
    sy.add_argument("--set", action="append", metavar="KEY=VALUE", help="the effect's settings (and any others)")
    sy.add_argument("--noise", type=float, default=0.0, help="Gaussian noise on the rebound [pp] (default 0)")
    sy.add_argument("--range-noise", type=float, default=None, help="noise on the range [mm] (default 10 x --noise)")
    sy.add_argument("--design", default=None, help="CSV of design points (aggregate_mm, spray_distance_m, "
                                                   "contraction_angle_deg); default the 8 field groups")
    sy.add_argument("--out", required=True, help="CSV to write (field-data schema)")
    sy.add_argument("--seeds", type=int, default=3, help="seeds averaged per design point (default 3)")
    sy.add_argument("--quick", action="store_true", help="quick preset")
    sy.add_argument("--params", default=None, help="TOML [settings] (e.g. a calibration's fitted.toml)")
    _add_batch(sy)
    _add_runtime(sy)
    sy.set_defaults(func=cmd_synth)
    pr = sub.add_parser("proof", help="synthetic proof of the residual analysis: data made with a known effect "
                                      "(or none) at several strengths and seeds, traced; the confusion table")
    _add_base_fit(pr)
    pr.add_argument("--out", default=None, help="output folder (default outputs/proof)")
    pr.add_argument("--quick", action="store_true", help="quick preset")
    pr.add_argument("--check-seeds", type=int, default=None, help="seeds of the check runs (3; quick 2)")
    pr.add_argument("--synth-seeds", default="1001,1002", help="simulator seeds, one synthetic data set each")
    pr.add_argument("--noise", type=float, default=0.3, help="measurement noise on the rebound [pp] (x10 mm on range)")
    pr.add_argument("--noise-draws", type=int, default=3, help="noise draws per synthetic data set (default 3)")
    _add_batch(pr)
    _add_runtime(pr)
    pr.set_defaults(func=cmd_proof)
    return p


def scene_script(command: str, out_dir: str, argv: list[str]) -> int:
    """Entry of the scene scripts: ``command`` with the quick preset and 2 seeds unless the
    arguments say otherwise (``--default`` selects the default preset)."""
    args = list(argv)
    defaults = [command, "--out", out_dir]
    if "--seeds" not in args:
        defaults += ["--seeds", "2"]
    if "--default" in args:
        args.remove("--default")
    else:
        defaults.append("--quick")
    return main(defaults + args)


def main(argv: list[str] | None = None) -> int:
    import contextlib
    import os

    from ..errors import SettingError

    args = build_parser().parse_args(argv)
    machine = getattr(args, "json", False)
    if machine:
        # keep stdout a clean JSON document: Taichi's banner would go there
        os.environ["ENABLE_TAICHI_HEADER_PRINT"] = "0"
    try:
        if machine:
            real_stdout = sys.stdout
            with contextlib.redirect_stdout(sys.stderr):
                args.out = real_stdout
                args.out_stream = real_stdout
                return args.func(args)
        args.out_stream = sys.stdout
        if not hasattr(args, "out") or args.func is cmd_verify:
            args.out = sys.stdout
        return args.func(args)
    except SettingError as e:
        print(f"shotcrete: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
