"""The spraying run's progress bar: simulated time, steps, particles on the wall, gone and
still coming, and the time left (tqdm)."""

from __future__ import annotations

import sys
import time

import numpy as np


def progress_bar(max_time_s: float):
    from tqdm import tqdm

    return tqdm(
        total=round(max_time_s, 4),
        unit="s(sim)",
        dynamic_ncols=True,
        mininterval=1.0,
        bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} s simulated [{elapsed}<{remaining}{postfix}]",
    )


def show_progress(bar, scene, xs: np.ndarray, vs: np.ndarray, act: np.ndarray, incoming: np.ndarray) -> None:
    """The bar at the end of a chunk: steps, particles near the wall and slow, gone, coming."""
    sim = scene.sim
    near = act & (xs[:, 0] > scene.cfg.spray_distance_m - 0.3) & (np.linalg.norm(vs, axis=1) < 1.0)
    bar.set_postfix(
        {
            "steps": sim.steps,
            "on wall": int(near.sum()),
            "left domain": sim.removed_count,
            "incoming": int(incoming.sum()),
        },
        refresh=False,
    )
    bar.n = round(sim.time, 4)
    bar.refresh()


class ProgressLog:
    """One line every ``every_s`` seconds of wall time for runs without a bar (batch workers,
    whose output goes to a log file): simulated time, steps, what was sprayed, what sticks and
    what rebounded so far, and the most time left (the run may stop earlier on its rest or
    bracket rule).  ``write`` gets each line (default: standard error, flushed)."""

    def __init__(self, label: str, every_s: float = 60.0, write=None) -> None:
        self.label, self.every_s = label, float(every_s)
        self.write = write if write is not None else _to_stderr
        self.t0 = self.last = time.perf_counter()
        self.sim0 = None  # the simulated time at the first look (a resumed run starts late)

    def due(self, sim_time: float) -> bool:
        if self.sim0 is None:
            self.sim0 = sim_time
            self.t0 = self.last = time.perf_counter()
        return time.perf_counter() - self.last >= self.every_s

    def show(self, scene, snap: dict, arrived_at) -> None:
        """Write the line now (the caller asks :meth:`due` first: classifying costs a pass)."""
        from . import measure

        stuck = measure.classify(scene, snap)["stuck"]
        t, steps, _, _, reb, _, stuck_kg, sprayed_kg = scene.trace_row(snap, stuck, arrived_at, self.t0)[:8]
        now = time.perf_counter()
        wall = now - self.t0
        t_max = scene.cfg.max_time_s
        rate = (t - self.sim0) / wall if wall > 0 else 0.0  # simulated s per wall s
        left = (t_max - t) / rate if rate > 0 else float("nan")
        feed = scene.feed
        fed = f", fed {feed.next}/{feed.copies}" if feed is not None else ""
        self.write(
            f"  {self.label}: {t:.3f}/{t_max:.3f} s simulated, {steps:,} steps{fed}; sprayed "
            f"{sprayed_kg:.3f} kg, stuck {stuck_kg:.3f} kg, rebound so far {reb:.1f} %"
            f"{'' if arrived_at is not None else ' (jet still arriving)'}; {_span(wall)} spraying, "
            + (f"at most {_span(left)} left" if left == left else "time left not known yet")
        )
        self.last = now


def _span(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.0f} min"


def _to_stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)
