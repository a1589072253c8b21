"""One spraying run with its outputs: the unit of work of every batch (``batch/executor.py``)."""

from __future__ import annotations


def run_spray(
    cfg: dict,
    seed: int,
    arch: str,
    frames_dir: str | None = None,
    output: dict | None = None,
    trace_csv: str | None = None,
) -> dict:
    """Run one spraying simulation in this process, with its optional outputs: side/front
    frames into ``frames_dir``; ``output``: VTU series, checkpoints, live view
    (``output/run.py``); ``trace_csv``: the figures over time.  ``cfg``: the settings as
    ``SprayConfig.as_dict`` gives them."""
    from .. import runtime

    runtime.init(arch=arch, threads=1)
    from .scene import SprayScene
    from .settings import SprayConfig

    outputs = None
    if output is not None:
        from ..output.run import RunOutputs

        outputs = RunOutputs(output)
    return SprayScene(SprayConfig.from_dict(cfg), seed).run(
        progress=False, frames_dir=frames_dir, output=outputs, trace_csv=trace_csv
    )
