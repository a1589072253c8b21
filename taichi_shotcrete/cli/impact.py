"""``shotcrete impact``: the single-impact bed experiment, P(rebound | d, v, h)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from .common import base_config, init_runtime, preset_name, publish


def _floats(text: str, name: str) -> list[float]:
    from ..errors import SettingError

    try:
        out = [float(v) for v in str(text).split(",") if v.strip()]
    except ValueError:
        raise SettingError(name, text, "numbers, comma separated") from None
    if not out:
        raise SettingError(name, text, "one or more numbers, comma separated")
    return out


def cmd_impact(args) -> int:
    from ..shotcrete.impact import impact_markdown, run_impacts

    sizes = _floats(args.aggregate_mm, "--aggregate-mm")
    speeds = _floats(args.speed, "--speed")
    beds = _floats(args.bed_mm, "--bed-mm")
    init_runtime(args)  # --threads 1: the serial fused step, the fastest on one core
    cfg = base_config(args)
    out = args.out or os.path.join("outputs", "impact")
    print(
        f"shotcrete impact: stones {sizes} mm at {speeds} m/s on beds {beds} mm of the {args.bed_mix} mix, "
        f"{args.trials} trials each -> {out}",
        file=sys.stderr,
        flush=True,
    )
    rows = run_impacts(
        cfg,
        sizes,
        speeds,
        beds,
        args.trials,
        out,
        seed=args.seed,
        bed_mix=args.bed_mix,
        trial_s=args.trial_ms / 1e3,
        log=lambda m: print(m, file=sys.stderr, flush=True),
    )
    text = impact_markdown(rows)
    print(text, file=args.out_stream, end="")
    print(f"written: {os.path.join(out, 'impact.csv')}, impact.json, impact.png", file=args.out_stream)
    publish(args, f"impact-{preset_name(args)}", text, [Path(out, "impact.png")])
    return 0
