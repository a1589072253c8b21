"""How paste holds, one physical change at a time (issue 24's measurements).

    python scenes/adhesion_steps.py                      # quick preset, continuous, 1 seed each
    python scenes/adhesion_steps.py --seeds 3 --mode batch --publish docs/results

Runs the same spray (15 mm, 1.0 m, 6 deg unless ``--set`` says otherwise) with the settings of
each step in ``STEPS``, every step keeping the ones before it, and writes OUT/steps.md,
OUT/steps.json and OUT/steps.png: rebound (with its ci95 over seeds), the mortar's and the
aggregate's rebound, the spray range, the layer's thickness (continuous), bonds formed and
broken, and the wall time.  It shows which change moves what, from Table 6 as read to the
bounded, impact-formed, moment-free paste bonds.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

#: (name, settings added at this step); each step keeps the settings of the steps before it
STEPS = [
    ("Table 6 as read", {}),
    ("paste damping 0.8, dashpots never pull", {"paste_damping_ratio": "0.8", "dashpot_no_tension": "true"}),
    ("bonds form on impact (overlap 0.02 R)", {"bond_formation": "impact"}),
    (
        "bond strength x 37.7, rupture stretch 0.5 R",
        {"bond_strength_scale": "37.7", "bond_rupture_stretch": "0.5"},
    ),
    ("no bending in the bonds' strength (mcf 0)", {"bond_moment_factor": "0"}),
    ("impact threshold 0.002 R", {"bond_impact_overlap": "0.002"}),
]


def main(argv=None) -> int:
    from taichi_shotcrete import runtime
    from taichi_shotcrete.batch.replicates import ci95, run_seeds
    from taichi_shotcrete.cli.common import parse_sets, publish
    from taichi_shotcrete.shotcrete import preset

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--mode", choices=("batch", "continuous"), default="continuous")
    p.add_argument("--spray-mass-kg", type=float, default=0.6, help="continuous: mass sprayed (default 0.6)")
    p.add_argument("--feed-rate-kg-s", type=float, default=10.0, help="continuous: feed rate (default 10)")
    p.add_argument("--default-preset", action="store_true", help="the default preset (quick otherwise)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument(
        "--steps",
        default=None,
        help="the steps to run, comma separated (default: all); step 0 (Table 6 as read) always runs, "
        "as the reference",
    )
    p.add_argument("--out", default="outputs/adhesion_steps")
    p.add_argument("--publish", default=None, metavar="DIR")
    args = p.parse_args(argv)
    args.quick = not args.default_preset
    args.argv = ["(scenes/adhesion_steps.py)", *(argv if argv is not None else sys.argv[1:])]
    if args.seeds < 1:
        from taichi_shotcrete.errors import SettingError

        raise SettingError("--seeds", args.seeds, "an integer >= 1")
    runtime.init(arch="cpu", threads=1)
    base = dict(parse_sets(args.set))
    if args.mode == "continuous":
        base |= {
            "spray_mode": "continuous",
            "spray_mass_kg": str(args.spray_mass_kg),
            "feed_rate_kg_s": str(args.feed_rate_kg_s),
        }
    cfg0 = preset("quick" if args.quick else "default").with_settings(base)  # checked before any run
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    wanted = list(range(len(STEPS))) if args.steps is None else _step_numbers(args.steps)
    for k in wanted:
        if not 0 <= k < len(STEPS):
            from taichi_shotcrete.errors import SettingError

            raise SettingError("--steps", args.steps, f"step numbers within 0 .. {len(STEPS) - 1}")
    wanted = sorted(set(wanted) | {0})  # the reference: Table 6 as read
    rows, acc = [], {}
    for k, (name, sets) in enumerate(STEPS):
        acc |= sets
        if k not in wanted:
            continue
        cfg = cfg0.with_settings(acc)
        runs = run_seeds(cfg, args.seeds, str(out / f"step_{k}"), log=lambda m: print(m, file=sys.stderr))
        reb = [r["rebound_pct"] for r in runs]
        m, h = ci95(reb)
        b = [r["bonds"] for r in runs]
        row = {
            "step": k,
            "name": name,
            "settings": dict(acc),
            "rebound_pct": m,
            "rebound_pct_ci95": h,
            "rebound_mortar_pct": float(np.mean([r["rebound_mortar_pct"] for r in runs])),
            "rebound_aggregate_pct": float(np.mean([r["rebound_aggregate_pct"] for r in runs])),
            "spray_range_mm": float(np.mean([r["spray_range_mm"] for r in runs])),
            "layer_mm": float(np.mean([(r.get("continuous") or {}).get("layer_mm", np.nan) for r in runs])),
            "bonds_formed": float(np.mean([x["formed"] for x in b])),
            "bonds_broken": float(
                np.mean([x["broken_tension"] + x["broken_shear"] + x.get("broken_gap", 0) for x in b])
            ),
            "mass_sprayed_kg": float(np.mean([r["mass_sprayed_kg"] for r in runs])),
            "wall_time_s": float(np.mean([r["wall_time_s"] for r in runs])),
        }
        rows.append(row)
        print(f"step {k} ({name}): rebound {m:.1f} %", file=sys.stderr, flush=True)
        (out / "steps.json").write_text(
            json.dumps({"seeds": args.seeds, "mode": args.mode, "rows": rows}, indent=1)
        )
    text = _markdown(rows, args)
    (out / "steps.md").write_text(text)
    _plot(rows, out / "steps.png")
    print(text)
    publish(args, f"adhesion-steps-{args.mode}", text, [out / "steps.png"])
    return 0


def _step_numbers(text: str) -> list[int]:
    try:
        return [int(v) for v in text.split(",")]
    except ValueError:
        from taichi_shotcrete.errors import SettingError

        allowed = f"step numbers within 0 .. {len(STEPS) - 1}, comma separated"
        raise SettingError("--steps", text, allowed) from None


def _broken(b: dict) -> int:
    return b["broken_tension"] + b["broken_shear"] + b.get("broken_gap", 0)


def _fmt(h: float) -> str:
    return "n/a" if not np.isfinite(h) else f"{h:.1f}"


def _markdown(rows: list, args) -> str:
    L = [
        f"{args.mode} spraying, {args.seeds} seed(s) a step"
        + (f", {args.spray_mass_kg} kg at {args.feed_rate_kg_s} kg/s" if args.mode == "continuous" else "")
        + "; each step keeps the settings of the steps above it.",
        "",
        "| step | change | rebound % | ci95 | mortar % | aggregate % | range mm | layer mm | bonds formed "
        "| broken | sprayed kg | wall s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        L.append(
            f"| {r['step']} | {r['name']} | {r['rebound_pct']:.1f} | {_fmt(r['rebound_pct_ci95'])} | "
            f"{r['rebound_mortar_pct']:.1f} | {r['rebound_aggregate_pct']:.1f} | {r['spray_range_mm']:.0f} | "
            f"{r['layer_mm']:.1f} | {r['bonds_formed']:.0f} | {r['bonds_broken']:.0f} | "
            f"{r['mass_sprayed_kg']:.3f} | {r['wall_time_s']:.0f} |"
        )
    return "\n".join(L) + "\n"


def _plot(rows: list, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    k = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(8, 4.2))
    w = 0.27
    err = [0 if not np.isfinite(r["rebound_pct_ci95"]) else r["rebound_pct_ci95"] for r in rows]
    ax.bar(k - w, [r["rebound_pct"] for r in rows], w, yerr=err, capsize=3, label="all")
    ax.bar(k, [r["rebound_mortar_pct"] for r in rows], w, label="mortar")
    ax.bar(k + w, [r["rebound_aggregate_pct"] for r in rows], w, label="aggregate")
    ax.set_xticks(k, [f"{r['step']}" for r in rows])
    ax.set_xlabel("step (steps.md names them)")
    ax.set_ylabel("rebound by mass [%]")
    ax.set_ylim(0, 105)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
