"""The spraying run's progress bar: simulated time, steps, particles on the wall, gone and
still coming, and the time left (tqdm)."""

from __future__ import annotations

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
