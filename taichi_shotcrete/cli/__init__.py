"""The ``shotcrete`` command: a thin face over the package.

Subcommands (their modules in brackets; shared options in :mod:`.common`):
    verify [NAME ...] [--json]                         verification cases, closed forms [verify]
    run [spray] --set k=v --seeds N --out DIR          spray one setting over N seeds [run]
    field-test --seeds N --out DIR [--quick]           the paper's 8 field groups [run]
    render RUN_DIR --movie                             frames and a movie of a VTU series [output]
    bonds [--set k=v] [--params FILE] [--json]         the bonds in closed form, capture margins [bonds]
    impact --aggregate-mm D --speed V --bed-mm H       P(rebound) of single stones on a fresh bed [impact]
    calibrate --data CSV --out DIR [--quick]           fit to measured data [calibrate]
    sweep distance|angle --out DIR [--params FILE]     the paper's Tables 7 and 8 [calibrate]
    loop --data CSV --out DIR [--quick]                residual -> missing effect -> before/after [loop]
    synth --effect NAME --set k=v --noise PP --out CSV synthetic data with an undeclared effect [loop]
    proof --out DIR [--quick]                          synthetic proof of the residual analysis [loop]
"""

from __future__ import annotations

import argparse
import sys

from ..calibration.candidates import CANDIDATES
from .bonds import cmd_bonds
from .calibrate import cmd_calibrate, cmd_sweep
from .common import BASE_FIT, BATCH, RUNTIME, add_options
from .impact import cmd_impact
from .loop import cmd_loop, cmd_proof, cmd_synth
from .output import add_render_parser, add_run_options
from .run import cmd_field_test, cmd_run
from .verify import cmd_verify

CANDIDATE_NAMES = ", ".join(CANDIDATES)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="shotcrete", description="DEM simulator of wet-mix shotcrete spraying")
    sub = p.add_subparsers(dest="command", required=True)

    v = sub.add_parser("verify", help="run the physics verification cases")
    v.add_argument("names", nargs="*", help="case names (default: all)")
    v.add_argument("--json", action="store_true", help="print a JSON list instead of a table")
    add_options(v, *RUNTIME)
    v.set_defaults(func=cmd_verify)

    r = sub.add_parser("run", help="spray one setting over N seeds (rebound rate, spray range)")
    r.add_argument("scene", nargs="?", default="spray", help="scene (default spray)")
    add_options(
        r,
        "set",
        "params",
        "seeds",
        "out",
        "quick",
        "workers",
        set="change a scene setting (repeatable)",
        params="TOML [settings] applied before --set: a calibration's fitted.toml, or a set the "
        "package ships: 'calibrated-quick' (the first calibration, quick preset), 'pfc-faithful' "
        "(the paper's PFC protocol), 'impact-bonds' (the rebuilt adhesion, uncalibrated)",
        seeds="replicates with different packings (default 3)",
        out="output folder (default outputs/run)",
        quick="small batch preset for tests and first tries",
    )
    r.add_argument("--frames", action="store_true", help="draw side/front views of seed 1 into OUT/frames")
    r.add_argument(
        "--trace",
        action="store_true",
        help="write each seed's figures over time (rebound, range, deposit speeds at every stuck "
        "check) to OUT/trace/seed_K.csv and draw OUT/trace.png",
    )
    add_run_options(r)
    add_options(r, "publish", *RUNTIME)
    r.set_defaults(func=cmd_run)

    add_render_parser(sub)

    bo = sub.add_parser(
        "bonds", help="the bonds of a parameter set in closed form: stretch, capacity, capture margins"
    )
    add_options(
        bo,
        "set",
        "params",
        "quick",
        params="TOML [settings] applied before --set (a calibration's "
        "fitted.toml, calibrated-quick, pfc-faithful)",
    )
    bo.add_argument("--json", action="store_true", help="print one JSON object instead of the tables")
    bo.set_defaults(func=cmd_bonds)

    im = sub.add_parser(
        "impact", help="single-impact bed experiment: P(rebound) of one stone shot onto a fresh bed"
    )
    im.add_argument("--aggregate-mm", default="15", help="stone diameters, comma separated; 0: a mortar ball")
    im.add_argument("--speed", default="20", help="impact speeds [m/s], comma separated (default 20)")
    im.add_argument(
        "--bed-mm", default="0,10,20,40", help="bed thicknesses [mm], comma separated; 0: the bare wall"
    )
    im.add_argument("--trials", type=int, default=30, help="shots per stone, speed and bed (default 30)")
    im.add_argument("--seed", type=int, default=1, help="seed of the beds and the impact points (default 1)")
    im.add_argument(
        "--trial-ms",
        type=float,
        default=30.0,
        help="the most a trial runs [ms] before it counts as undecided (kept; default 30)",
    )
    im.add_argument(
        "--bed-mix",
        default="run",
        help="the beds' mix: run (the run's aggregate_mm, the default) or own (each stone on a bed of its "
        "own aggregate class, as in a field group of that class)",
    )
    add_options(
        im,
        "out",
        "set",
        "params",
        "quick",
        "publish",
        *RUNTIME,
        out="output folder (default outputs/impact)",
        params="TOML [settings] applied before --set (a calibration's fitted.toml, calibrated-quick, "
        "pfc-faithful)",
    )
    im.set_defaults(func=cmd_impact)

    ft = sub.add_parser("field-test", help="run the paper's 8 field-test groups (Table 3)")
    add_options(
        ft,
        "seeds",
        "out",
        "quick",
        "set",
        "data",
        "params",
        "publish",
        *BATCH,
        *RUNTIME,
        seeds="replicates per group (default 3)",
        out="output folder (default outputs/field_test)",
        set="change a scene setting for all groups",
        data="CSV of groups in the field-test schema (default: Table 3)",
    )
    ft.add_argument(
        "--target-ci95",
        type=float,
        default=None,
        metavar="PP",
        help="add seeds, in rounds, to each group whose rebound's 95 %% half-width is above PP, as many as "
        "its spread needs (at most twice its count a round, at most --max-seeds); default: --seeds each",
    )
    ft.add_argument(
        "--max-seeds", type=int, default=64, help="seeds a group may reach with --target-ci95 (default 64)"
    )
    ft.set_defaults(func=cmd_field_test)

    ca = sub.add_parser(
        "calibrate", help="fit model parameters to measured field data (with leave-one-group-out)"
    )
    add_options(
        ca,
        "data",
        "out",
        "quick",
        "param",
        "space",
        "points",
        out="output folder (default outputs/calibrate)",
        quick="quick preset and a small design (minutes)",
        param="a parameter to fit (repeatable; default bond_strength_scale=3:1000, friction_scale=0.3:3)",
        points="design points (default 4 x parameters + 4; quick: + 3)",
    )
    add_options(
        ca,
        "seeds",
        "check_seeds",
        seeds={"default": None, "help": "seeds per design point and group (default 1)"},
        check_seeds="seeds of the check at the fit (default 3; quick 2)",
    )
    ca.add_argument("--weight-rebound", type=float, default=1.0, help="weight of (rebound error / 1 pp)^2")
    ca.add_argument("--weight-range", type=float, default=1.0, help="weight of (range error / 10 mm)^2")
    add_options(ca, "params", "set", params="TOML [settings] applied before the fit")
    ca.add_argument(
        "--fit-only",
        action="store_true",
        help="stop after the fit from the design runs "
        "(OUT/fit.json: leave-one-group-out figures; no check runs)",
    )
    ca.add_argument(
        "--refine",
        type=int,
        default=0,
        help="rounds of sequential design: the fit joins the design "
        "and is fitted again (each round one check run per group and check seed; default 0)",
    )
    add_options(ca, "emulator")
    add_options(
        ca,
        "store",
        "publish",
        *BATCH,
        *RUNTIME,
        store="folder of stored runs (default OUT/runs; share it with loop, "
        "or between fits of different designs)",
    )
    ca.set_defaults(func=cmd_calibrate)

    sw = sub.add_parser(
        "sweep", help="the paper's spray-distance (Table 7) or contraction-angle (Table 8) study"
    )
    sw.add_argument("study", choices=["distance", "angle"], help="which study")
    add_options(sw, "out", "quick", "seeds", "params", out="output folder (default outputs/sweep_<study>)")
    sw.add_argument(
        "--classes", default=None, help="aggregate classes, comma separated (default 5-11,11-17,17-25)"
    )
    sw.add_argument("--values", default=None, help="the swept values, comma separated (default the paper's)")
    add_options(
        sw,
        "set",
        "store",
        "publish",
        *BATCH,
        *RUNTIME,
        store="folder of stored runs (default OUT/runs; share it with calibrate and loop)",
    )
    sw.set_defaults(func=cmd_sweep)

    lp = sub.add_parser(
        "loop", help="residual analysis: trace the misfit to a missing effect, add it, report"
    )
    add_options(
        lp,
        *BASE_FIT,
        "out",
        "quick",
        "seeds",
        "check_seeds",
        params="TOML [settings] applied to every run",
        out="output folder (default outputs/loop)",
        quick="quick preset, small designs, at most one effect",
        seeds={"default": 1, "help": "seeds per design point (default 1)"},
        check_seeds="seeds of the checks and signatures (3; quick 2)",
    )
    lp.add_argument(
        "--rank-only",
        action="store_true",
        help="stop after ranking the candidates (no recalibration with the best one)",
    )
    lp.add_argument(
        "--add",
        default=None,
        metavar="NAME[,NAME...]",
        help="add these candidate effects in this order and recalibrate with each, whatever the "
        "structure test and the ranking say (both still reported; report.json 'forced')",
    )
    lp.add_argument(
        "--no-prefetch",
        action="store_true",
        help="run a step's signature runs only after its check runs found structure beyond noise "
        "(default: in one batch with them, so no worker idles)",
    )
    lp.add_argument(
        "--signature-seeds",
        type=int,
        default=None,
        help="seeds of each candidate's signature runs and their pairs without it, after the check "
        "runs' seeds (default as many as check seeds, at least 2; quick 2; 1 runs with a warning: one "
        "reference run per group shared by every signature)",
    )
    lp.add_argument(
        "--verdict",
        default="nested",
        metavar="nested|ranking",
        help="what adds an effect: nested (default: nested leave-one-group-out against a generic "
        "discrepancy, family-wise test) or ranking (the old rule: penalised LOO gain > 0 and "
        "permutation p < 0.05); both are computed and reported",
    )
    lp.add_argument(
        "--max-effects", type=int, default=None, help="effects to add at most (default 2; quick 1)"
    )
    lp.add_argument(
        "--candidates",
        default=None,
        metavar="NAME[,NAME...]",
        help=f"candidate effects to try (default all: {CANDIDATE_NAMES}); each costs its signature runs",
    )
    lp.add_argument(
        "--power-trials",
        type=int,
        default=0,
        metavar="N",
        help="after the first ranking, estimate how strong each candidate must be to be found, from N "
        "synthetic residuals per case on the measured signatures and seed spread (no new runs; "
        "DIR/power.md; default 0: off)",
    )
    add_options(lp, "emulator")
    lp.add_argument(
        "--discriminate",
        type=int,
        default=0,
        metavar="N",
        help="make the N runs each step's design places where the null model and its nearest rival "
        "differ most (seeds after the check and reference seeds), and compare again on them; the "
        "comparison after the runs decides (default 0: the design is a plan only)",
    )
    lp.add_argument(
        "--measurement-sd",
        default="0.3,3",
        metavar="PP,MM|interactions",
        help="sd of a measured rebound [pp] and range [mm]: assumed (default 0.3,3), or interactions: "
        "estimated from the data's interaction contrasts (a full two-level factorial design, as the field's)",
    )
    add_options(lp, "publish", *BATCH, *RUNTIME)
    lp.set_defaults(func=cmd_loop)

    sy = sub.add_parser(
        "synth", help="synthetic 'measured' data from the simulator with an effect switched on"
    )
    sy.add_argument("--effect", default="none", help=f"a candidate effect ({CANDIDATE_NAMES}) or none")
    add_options(sy, "set", set="the effect's settings (and any others)")
    sy.add_argument("--noise", type=float, default=0.0, help="Gaussian noise on the rebound [pp] (default 0)")
    sy.add_argument(
        "--range-noise", type=float, default=None, help="noise on the range [mm] (default 10 x --noise)"
    )
    sy.add_argument(
        "--design",
        default=None,
        help="CSV of design points (aggregate_mm, spray_distance_m, "
        "contraction_angle_deg); default the 8 field groups",
    )
    add_options(
        sy,
        "out",
        "seeds",
        "quick",
        "params",
        *BATCH,
        *RUNTIME,
        out={"required": True, "help": "CSV to write (field-data schema)"},
        seeds="seeds averaged per design point (default 3)",
        quick="quick preset",
        params="TOML [settings] (e.g. a calibration's fitted.toml)",
    )
    sy.set_defaults(func=cmd_synth)

    pr = sub.add_parser(
        "proof",
        help="synthetic proof of the residual analysis: data made with a known effect "
        "(or none) at several strengths and seeds, traced; the confusion table",
    )
    add_options(
        pr,
        *BASE_FIT,
        "out",
        "quick",
        "check_seeds",
        params="TOML [settings] applied to every run",
        out="output folder (default outputs/proof)",
        quick="quick preset",
    )
    pr.add_argument("--synth-seeds", default="1001,1002", help="simulator seeds, one synthetic data set each")
    pr.add_argument(
        "--noise", type=float, default=0.3, help="measurement noise on the rebound [pp] (x10 mm on range)"
    )
    pr.add_argument(
        "--noise-draws", type=int, default=3, help="noise draws per synthetic data set (default 3)"
    )
    pr.add_argument(
        "--signature-seeds",
        type=int,
        default=2,
        help="seeds of each candidate's signature runs and their pairs without it (default 2)",
    )
    pr.add_argument(
        "--offset",
        default=None,
        metavar="PP,MM",
        help="the cases offset and discrepancy: a constant added to every group (default 3 x the data's sd)",
    )
    pr.add_argument(
        "--stand-in-datasets",
        type=int,
        default=200,
        help="data sets a case of the closed-form stand-in on the measured signatures (default 200)",
    )
    add_options(pr, "publish", *BATCH, *RUNTIME)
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
    args.argv = list(sys.argv[1:] if argv is None else argv)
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
