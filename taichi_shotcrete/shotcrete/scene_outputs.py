"""What the spraying scene gives its writers (``output/``, which take arrays, not the scene):
its geometry and colour ranges, each particle's state, its part of a checkpoint, and the
figures a trace records."""

from __future__ import annotations

import time

import numpy as np

from . import measure
from .stop_rules import deposit_speeds


class SceneOutputs:
    """The writers' view of a :class:`~.scene.SprayScene` (mixed into it)."""

    def trace_row(self, snap: dict, stuck: np.ndarray, arrived_at, t0: float) -> tuple:
        """The figures the run would report if it stopped now (``TRACE_COLUMNS``): the rebound
        rate and spray range by ``measure``'s rules (what left the nozzle and is neither stuck
        nor still flying towards the wall is rebound), the deposit's mass and its speeds as
        the rest rule sees them, and the mass carrying ``deposit_local_damping``.  Before the
        arrival the rebound counts the jet still in the air, so only rows with ``arrived`` = 1
        are figures of the finished spray."""
        m = self.mass
        cls = measure.outcome(self, snap, measure.split(self, snap, stuck))
        rng_mm, _ = measure.spray_range(self, stuck, m, snap["x"])
        med, com = (
            deposit_speeds(m[stuck], snap["v"][: len(m)][stuck]) if stuck.any() else (float("nan"),) * 2
        )
        damped = self.deposit_damped
        sprayed_kg = m[cls["sprayed"]].sum()
        return (
            self.sim.time,
            self.sim.steps,
            time.perf_counter() - t0,
            int(arrived_at is not None),
            measure.pct(m[cls["rebound"]].sum(), sprayed_kg),
            rng_mm,
            m[stuck].sum(),
            sprayed_kg,
            med,
            com,
            m[damped].sum() if damped is not None else 0.0,
        )

    def output_info(self) -> dict:
        """What the writers need to know of the scene (``scene.json``: geometry and the ranges
        of the colour scales)."""
        return self.geometry.info() | {
            "speed_m_s": float(self.cfg.speed_m_s),
            "r_max_m": float(np.max(self.r)),
            "seed": int(self.seed),
        }

    def particle_states(self, snap: dict) -> np.ndarray:
        """State code of every particle (``output/vtk.py`` ``STATE_NAMES``; ``measure.py``)."""
        return measure.particle_states(self, snap)

    def checkpoint_state(self) -> tuple[dict, dict]:
        """The scene's part of a checkpoint: (numpy arrays, JSON-able values)."""
        arrays = {"left_nozzle": np.asarray(self.left_nozzle), "exit_v": np.asarray(self.exit_v)}
        if self._stuck_since is not None:  # the deposit damping's clock
            arrays["stuck_since"] = np.asarray(self._stuck_since, dtype=np.float64)
        if self.inserted is not None:  # continuous spraying: which copies have been fed
            arrays["inserted"] = np.asarray(self.inserted)
        values = {
            "feed": self.feed.state() if self.feed is not None else None,
            "cfg": self.cfg.as_dict(),
            "seed": self.seed,
            "mass_removed_before_launch": self.mass_removed_before_launch,
            "relax_report": self.relax_report,
            "timings": self.timings,
        }
        return arrays, values

    def restore_checkpoint_state(self, arrays: dict, values: dict) -> None:
        """Take back what :meth:`checkpoint_state` saved."""
        self.left_nozzle = np.array(arrays["left_nozzle"], dtype=bool)
        if "exit_v" in arrays:  # checkpoints written before the exit velocity was recorded lack it
            self.exit_v = np.array(arrays["exit_v"], dtype=float)
        if "inserted" in arrays:
            self.inserted = np.array(arrays["inserted"], dtype=bool)
        if values.get("feed") is not None:
            self.feed.restore(values["feed"])
        self._stuck_since = np.array(arrays["stuck_since"]) if "stuck_since" in arrays else None
        self.mass_removed_before_launch = float(values["mass_removed_before_launch"])
        self.relax_report = values["relax_report"]
        self.timings = dict(values["timings"])
