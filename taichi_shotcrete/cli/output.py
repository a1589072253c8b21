"""Command-line parts of the output package: the options of ``shotcrete run`` (``--vtu``,
``--vtu-every``, ``--checkpoint-every``, ``--view``, ``--resume``) and ``shotcrete render``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..errors import SettingError


def add_run_options(r: argparse.ArgumentParser) -> None:
    g = r.add_argument_group("output (VTU series, checkpoints, live view)")
    g.add_argument("--vtu", action="store_true", help="write seed 1's VTU/PVD series to OUT/vtu")
    g.add_argument(
        "--vtu-every",
        type=float,
        default=0.005,
        metavar="SECONDS",
        help="simulated seconds between VTU frames (default 0.005; 0: every step)",
    )
    g.add_argument(
        "--checkpoint-every",
        type=float,
        default=0.05,
        metavar="SECONDS",
        help="simulated seconds between checkpoints in OUT/checkpoints (default 0.05; 0: none)",
    )
    g.add_argument(
        "--view",
        action="store_true",
        help="live ti.ui view of seed 1 (a window with a display; else frames in OUT/view)",
    )
    g.add_argument(
        "--view-every",
        type=float,
        default=0.005,
        metavar="SECONDS",
        help="simulated seconds between saved view frames (default 0.005)",
    )
    g.add_argument(
        "--resume",
        default=None,
        metavar="DIR",
        help="continue a killed 'shotcrete run' in DIR with its settings.json",
    )


def apply_resume(args) -> None:
    """Take the settings of ``--resume DIR`` (its settings.json) into ``args``; checked."""
    from ..output.run import check_resume_dir

    d = check_resume_dir(args.resume)
    for flag, val in (("--set", args.set), ("--out", args.out), ("--quick", args.quick)):
        if val:
            raise SettingError(
                flag, val, "not given with --resume (the settings come from DIR/settings.json)"
            )
    from ..shotcrete.settings import SprayConfig

    st = json.loads((d / "settings.json").read_text())
    args.resume_cfg = SprayConfig.from_dict(st).validate()
    args.quick = st.get("preset") == "quick"
    args.seeds = int(st.get("seeds", args.seeds))
    args.params = st.get("params", args.params)  # what the killed run said it ran with
    args.out = str(d)
    o = st.get("output") or {}
    args.vtu = bool(o.get("vtu", False))
    args.vtu_every = float(o.get("vtu_every_s", args.vtu_every))
    args.checkpoint_every = float(o.get("checkpoint_every_s", args.checkpoint_every))
    args.view = bool(args.view or o.get("view", False))
    args.view_every = float(o.get("view_every_s", args.view_every))
    # frames and the trace go on where the killed run left them (its checkpoint holds the counters)
    args.frames = bool(args.frames or st.get("frames", False))
    args.trace = bool(args.trace or st.get("trace", False))


def run_options(args, out: str) -> dict:
    """The checked output options of ``shotcrete run`` (``output.run.options``)."""
    from ..output.run import options

    return options(
        out,
        vtu=args.vtu,
        vtu_every_s=args.vtu_every,
        checkpoint_every_s=args.checkpoint_every,
        view=args.view,
        view_every_s=args.view_every,
    )


def stored(opts: dict) -> dict:
    """The options as stored in OUT/settings.json (no folder: it is the run's own)."""
    return {"output": {k: v for k, v in opts.items() if k != "out_dir"}}


def add_render_parser(sub) -> None:
    p = sub.add_parser("render", help="PNG frames and an MP4 movie of a run's VTU series (off screen)")
    p.add_argument("run_dir", metavar="RUN_DIR", help="folder of a 'shotcrete run --vtu' (reads RUN_DIR/vtu)")
    p.add_argument("--movie", action="store_true", help="also write RUN_DIR/render/spray.mp4")
    p.add_argument("--color-by", default="state", help="state or speed (default state)")
    p.add_argument("--fps", type=int, default=10, help="movie frames per second (default 10)")
    p.add_argument("--every", type=int, default=1, help="render every k-th frame (default 1)")
    p.set_defaults(func=cmd_render)


def cmd_render(args) -> int:
    from ..output.render import COLOR_BY, frames_of, render_run

    d = Path(args.run_dir)
    frames_of(d / "vtu")  # a clear error before any work when there is no series
    if args.color_by not in COLOR_BY:
        raise SettingError("--color-by", args.color_by, " or ".join(COLOR_BY))
    print(f"shotcrete render: {d / 'vtu'} -> {d / 'render'}", file=sys.stderr, flush=True)
    r = render_run(
        d,
        movie=args.movie,
        color_by=args.color_by,
        fps=args.fps,
        every=args.every,
        log=lambda m: print(m, file=sys.stderr, flush=True),
    )
    print(
        f"{r['frames']} frames ({r['per_frame_s']:.2f} s each): {d / 'render'}/side_NNNN.png, front_NNNN.png"
        + (f", {r['movie']}" if r["movie"] else ""),
        file=args.out_stream,
    )
    return 0
