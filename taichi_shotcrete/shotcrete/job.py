"""One spraying run with its outputs: the unit of work of every batch (``batch/executor.py``)."""

from __future__ import annotations


def run_spray(
    cfg: dict,
    seed: int,
    arch: str,
    frames_dir: str | None = None,
    output: dict | None = None,
    trace_csv: str | None = None,
    progress_every_s: float = 60.0,
) -> dict:
    """Run one spraying simulation in this process, with its optional outputs: side/front
    frames into ``frames_dir``; ``output``: VTU series, checkpoints, live view
    (``output/run.py``); ``trace_csv``: the figures over time; a progress line on standard
    error every ``progress_every_s`` of wall time (0: none), since a batch worker has no bar.
    ``cfg``: the settings as ``SprayConfig.as_dict`` gives them."""
    from .. import runtime

    runtime.init(arch=arch, threads=1)
    from .progress import ProgressLog
    from .scene import SprayScene
    from .settings import SprayConfig

    outputs = None
    if output is not None:
        from ..output.run import RunOutputs

        outputs = RunOutputs(output)
    c = SprayConfig.from_dict(cfg)
    log = None
    if progress_every_s > 0:
        where = f"{c.aggregate_mm} mm, {c.spray_distance_m:g} m, {c.contraction_angle_deg:g} deg"
        log = ProgressLog(f"seed {seed} ({where})", every_s=progress_every_s)
    return SprayScene(c, seed).run(
        progress=False, frames_dir=frames_dir, output=outputs, trace_csv=trace_csv, log=log
    )
