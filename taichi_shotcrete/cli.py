"""The ``shotcrete`` command.

Subcommands:
    verify [NAME ...] [--json]   run the physics verification cases (closed forms, invariants)
    run [spray] --set k=v --seeds N --out DIR [--quick]   spray one setting over N seeds
    field-test --seeds N --out DIR [--quick]             the paper's 8 field groups
    run ... --vtu --view --resume DIR; render RUN_DIR --movie   output (output/cli.py)
"""

from __future__ import annotations

import argparse
import json
import sys
import time


def _add_runtime(p: argparse.ArgumentParser) -> None:
    p.add_argument("--arch", default="cpu", choices=["cpu", "cuda", "gpu", "vulkan"],
                   help="Taichi backend (default cpu)")
    p.add_argument("--threads", type=int, default=None, help="CPU threads (default: all cores)")
    p.add_argument("--precision", default="f64", choices=["f32", "f64"], help="real type (default f64)")


def _init(args) -> None:
    from . import runtime

    runtime.init(arch=args.arch, precision=args.precision, threads=args.threads)


def cmd_verify(args) -> int:
    from .verification import check_names, run_cases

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
    from .errors import SettingError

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

    from .shotcrete.replicates import run_seeds, summarize
    from .shotcrete.settings import preset

    if args.scene not in ("spray",):
        from .errors import SettingError

        raise SettingError("SCENE", args.scene, "spray")
    if args.resume:  # continue a killed run with its stored settings (output/cli.py)
        from .output.cli import apply_resume

        apply_resume(args)
    if args.seeds < 1:
        from .errors import SettingError

        raise SettingError("--seeds", args.seeds, "an integer >= 1")
    cfg = getattr(args, "resume_cfg", None)  # set by --resume
    if cfg is None:
        cfg = preset("quick" if args.quick else "default").with_settings(_parse_sets(args.set))
    out = args.out or os.path.join("outputs", "run")
    from .output.cli import run_options, stored

    output = run_options(args, out)
    os.makedirs(out, exist_ok=True)
    with open(os.path.join(out, "settings.json"), "w") as f:
        json.dump(cfg.as_dict() | {"preset": "quick" if args.quick else "default", "seeds": args.seeds}
                  | stored(output), f, indent=1)
    print(f"shotcrete run: {args.seeds} seed(s), aggregate {cfg.aggregate_mm} mm ({cfg.aggregate_size_is}), "
          f"distance {cfg.spray_distance_m} m, contraction {cfg.contraction_angle_deg} deg -> {out}",
          file=sys.stderr, flush=True)
    runs = run_seeds(cfg, args.seeds, out, workers=args.workers, arch=args.arch,
                     log=lambda m: print(m, file=sys.stderr, flush=True), frames=args.frames, output=output)
    summ = summarize(runs, cfg)
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump(summ, f, indent=1)
    print(f"rebound {summ['rebound_pct']:.2f} % +- {summ['rebound_pct_ci95']:.2f}  "
          f"spray range {summ['spray_range_mm']:.0f} mm +- {summ['spray_range_mm_ci95']:.0f}  "
          f"({summ['seeds']} seeds, 95 % CI)  -> {os.path.join(out, 'summary.json')}", file=args.out_stream)
    return 0


def cmd_field_test(args) -> int:
    """The 8 field groups: DIR/field_test.csv and DIR/field_test.png."""
    import os

    from .errors import SettingError
    from .shotcrete.field import run_field_test
    from .shotcrete.settings import preset

    if args.seeds < 1:
        raise SettingError("--seeds", args.seeds, "an integer >= 1")
    base = preset("quick" if args.quick else "default").with_settings(_parse_sets(args.set))
    out = args.out or os.path.join("outputs", "field_test")
    os.makedirs(out, exist_ok=True)
    print(f"shotcrete field-test: 8 groups x {args.seeds} seed(s), preset {'quick' if args.quick else 'default'}"
          f" -> {out}", file=sys.stderr, flush=True)
    rows = run_field_test(base, args.seeds, out, workers=args.workers, arch=args.arch,
                          log=lambda m: print(m, file=sys.stderr, flush=True))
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
    r.add_argument("--seeds", type=int, default=3, help="replicates with different packings (default 3)")
    r.add_argument("--out", default=None, help="output folder (default outputs/run)")
    r.add_argument("--quick", action="store_true", help="small batch preset for tests and first tries")
    r.add_argument("--workers", type=int, default=2, help="parallel runs in the local pool (default 2)")
    r.add_argument("--frames", action="store_true", help="draw side/front views of seed 1 into OUT/frames")
    from .output.cli import add_render_parser, add_run_options

    add_run_options(r)
    _add_runtime(r)
    r.set_defaults(func=cmd_run)
    add_render_parser(sub)
    ft = sub.add_parser("field-test", help="run the paper's 8 field-test groups (Table 3)")
    ft.add_argument("--seeds", type=int, default=3, help="replicates per group (default 3)")
    ft.add_argument("--out", default=None, help="output folder (default outputs/field_test)")
    ft.add_argument("--quick", action="store_true", help="small batch preset")
    ft.add_argument("--set", action="append", metavar="KEY=VALUE", help="change a scene setting for all groups")
    ft.add_argument("--workers", type=int, default=2, help="parallel runs in the local pool (default 2)")
    _add_runtime(ft)
    ft.set_defaults(func=cmd_field_test)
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

    from .errors import SettingError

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
