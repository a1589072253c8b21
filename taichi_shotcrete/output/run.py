"""What a spray run writes while it runs: the VTU series, checkpoints, the live view.

:class:`RunOutputs` is handed to ``SprayScene.run(output=...)``, which calls the hooks below
with itself; of the scene they use its ``sim`` and the methods ``output_info``,
``particle_states``, ``checkpoint_state``, ``restore_checkpoint_state`` and
``relaunch_from_checkpoint`` (the writers themselves take arrays).  The hooks:

* ``resume(scene)`` first: restores the checkpoint if there is one (returns the run-loop
  state) or returns ``None`` (the scene then relaxes and launches as usual);
* ``started(scene)`` once the jet is launched (or restored): attaches the VTU writer to the
  step loop (``Simulation.add_writer``, cadence in simulated seconds);
* ``chunk(scene, loop)`` at the top of every chunk of the run loop: the checkpoint (a chunk
  boundary, so a resumed loop takes exactly the same steps) and the live view;
* ``finished(scene)`` after the loop: a last VTU frame, the checkpoint removed.

Per-run options travel as a plain dict (``options(...)``) through the process pool.
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

from ..errors import SettingError
from . import checkpoint
from .vtk import VtuSeries, check_every


def options(
    out_dir: str | os.PathLike,
    vtu: bool = False,
    vtu_every_s: float = 0.005,
    checkpoint_every_s: float = 0.05,
    view: bool = False,
    view_every_s: float = 0.005,
) -> dict:
    """Checked output options of a replicate set (``vtu``/``view`` for seed 1 only;
    ``checkpoint_every_s`` = 0 turns checkpoints off)."""
    return {
        "out_dir": str(out_dir),
        "vtu": bool(vtu),
        "vtu_every_s": check_every("--vtu-every", vtu_every_s),
        "checkpoint_every_s": check_every("--checkpoint-every", checkpoint_every_s),
        "view": bool(view),
        "view_every_s": check_every("--view-every", view_every_s),
    }


def for_seed(opts: dict | None, seed: int) -> dict | None:
    """The options one seed's worker gets: file paths resolved."""
    if opts is None:
        return None
    out = Path(opts["out_dir"])
    first = seed == 1
    return {
        "vtu_dir": str(out / "vtu") if opts["vtu"] and first else None,
        "vtu_every_s": opts["vtu_every_s"],
        "checkpoint": str(out / "checkpoints" / f"seed_{seed}.npz")
        if opts["checkpoint_every_s"] > 0
        else None,
        "checkpoint_every_s": opts["checkpoint_every_s"],
        "view_dir": str(out / "view") if opts["view"] and first else None,
        "view_every_s": opts["view_every_s"],
    }


class RunOutputs:
    """Outputs of one run (see the module docstring); ``seed_opts`` from :func:`for_seed`."""

    def __init__(self, seed_opts: dict, log=None) -> None:
        self.o = dict(seed_opts)
        self.log = log or (lambda m: print(m, file=sys.stderr, flush=True))
        self.series: VtuSeries | None = None
        self.view = None
        self.resumed_from: float | None = None
        self.writers_next: list[float] = []
        self.next_checkpoint = 0.0
        self.checkpoints: list[dict] = []

    # ------------------------------------------------------------------ hooks
    def resume(self, scene) -> dict | None:
        path = self.o.get("checkpoint")
        if not path or not os.path.exists(path):
            return None
        sim = scene.sim
        scene.relaunch_from_checkpoint()
        _, values = scene.checkpoint_state()
        got = checkpoint.load(path, sim, expect={"cfg": values["cfg"], "seed": values["seed"]})
        scene.restore_checkpoint_state(got["arrays"], got["values"])
        self.resumed_from = sim.time
        self.writers_next = got["writers_next"]
        self.log(f"  seed {scene.seed}: resumed from {path} at t = {sim.time:.6g} s (step {sim.steps})")
        return got["loop"]

    def started(self, scene) -> None:
        sim = scene.sim
        every = self.o.get("checkpoint_every_s") or 0.0
        if every > 0:
            self.next_checkpoint = (math.floor(sim.time / every + 1e-9) + 1) * every
        if self.o.get("vtu_dir"):
            self.series = VtuSeries(self.o["vtu_dir"], resume_time=self.resumed_from)
            self.series.write_static(sim, scene.output_info())
            if self.resumed_from is None:
                self._frame(scene)  # t = 0, the launched batch
            every_vtu = self.o["vtu_every_s"]
            sim.add_writer(lambda s: self._frame(scene), every_vtu)
            if self.resumed_from is not None and self.writers_next:
                sim.writers[-1].next_time = self.writers_next[-1]
            else:  # frame 0 is written above: the next at t = every (every step when 0)
                sim.writers[-1].next_time = sim.time + every_vtu
        if self.o.get("view_dir"):
            from .live import LiveView

            self.view = LiveView(
                sim,
                scene.output_info(),
                self.o["view_dir"],
                scene.particle_states,
                every_s=self.o["view_every_s"],
            )

    def chunk(self, scene, loop: dict) -> None:
        sim = scene.sim
        path = self.o.get("checkpoint")
        if path and sim.time >= self.next_checkpoint - 1e-12:
            info = checkpoint.save(path, sim, loop, *scene.checkpoint_state())
            self.checkpoints.append(info)
            every = self.o["checkpoint_every_s"]
            self.next_checkpoint = (math.floor(sim.time / every + 1e-9) + 1) * every
        if self.view is not None:
            self.view.update()

    def _frame(self, scene) -> str:
        sim = scene.sim
        return self.series.write_frame(sim, scene.particle_states(sim.state.snapshot()))

    def finished(self, scene) -> None:
        if self.series is not None:
            last = self.series.frames[-1][0] if self.series.frames else -1.0
            if scene.sim.time > last:
                self._frame(scene)
        if self.view is not None:
            self.view.update(force=True)
            self.view.close()
        path = self.o.get("checkpoint")
        if path and os.path.exists(path):
            os.remove(path)  # the run's result is stored; a restart skips the seed


def check_resume_dir(path: str) -> Path:
    """The folder of ``--resume``: it must hold the ``settings.json`` of ``shotcrete run``."""
    p = Path(path)
    if not (p / "settings.json").is_file():
        raise SettingError("--resume", path, "a folder written by 'shotcrete run' (with settings.json)")
    return p
