"""Mix generation by grading (paper section 3.2).

Radii are drawn by phase until each phase's volume is reached: mortar radii uniform in
``mortar_radius_mm`` (2-3 mm), aggregate diameters uniform (by number) between the class
bounds (a single size when both are equal).  The solids occupy (1 - porosity) of the batch's
volume, split ``mortar_fraction`` : 1 - ``mortar_fraction`` by volume.  Centres are placed
uniformly at random in the batch cylinder, overlaps allowed; the scene then relaxes them as
the paper does (cycles with velocities zeroed every few cycles).
"""

from __future__ import annotations

import math

import numpy as np

MORTAR = 0
AGGREGATE = 1


def _draw_until(rng, volume: float, draw) -> np.ndarray:
    out = []
    total = 0.0
    while total < volume:
        r = draw()
        v = 4.0 / 3.0 * math.pi * r**3
        if total + 0.5 * v > volume and out:
            break
        out.append(r)
        total += v
    return np.array(out)


def grading(cfg, batch_volume: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Radii [m] and phase (MORTAR/AGGREGATE) of the batch's particles."""
    solids = (1.0 - cfg.porosity) * batch_volume
    v_m = cfg.mortar_fraction * solids
    v_a = solids - v_m
    m0, m1 = (x / 1e3 for x in cfg.mortar_radius_mm)
    d0, d1 = (x / 1e3 for x in cfg.aggregate_range_mm)
    r_m = _draw_until(rng, v_m, lambda: rng.uniform(m0, m1)) if v_m > 0 else np.zeros(0)
    r_a = _draw_until(rng, v_a, lambda: 0.5 * rng.uniform(d0, d1)) if v_a > 0 else np.zeros(0)
    r = np.concatenate([r_a, r_m])
    phase = np.concatenate([np.full(len(r_a), AGGREGATE), np.full(len(r_m), MORTAR)])
    return r, phase


def place_in_cylinder(
    r: np.ndarray, x0: float, x1: float, radius: float, rng: np.random.Generator
) -> np.ndarray:
    """Uniform random centres inside the cylinder x in [x0, x1], rho <= radius - r."""
    n = len(r)
    rho = np.sqrt(rng.uniform(0, 1, n)) * np.maximum(radius - r, 0.0)
    th = rng.uniform(0, 2 * math.pi, n)
    x = rng.uniform(x0 + r, np.maximum(x1 - r, x0 + r))
    return np.stack([x, rho * np.cos(th), rho * np.sin(th)], axis=1)


def solid_fractions(r: np.ndarray, phase: np.ndarray, batch_volume: float) -> dict:
    """Mortar share of the solids' volume and the porosity the radii give."""
    v = 4.0 / 3.0 * math.pi * r**3
    vs = v.sum()
    return {"mortar_fraction": float(v[phase == MORTAR].sum() / vs), "porosity": float(1 - vs / batch_volume)}


def particle_masses(c, r: np.ndarray, phase: np.ndarray) -> np.ndarray:
    """Masses [kg] of balls of radii ``r`` [m]: the mortar's or the aggregate's density."""
    return np.where(phase == MORTAR, c.mortar_density, c.aggregate_density) * 4 / 3 * math.pi * r**3


def copies_needed(c, batch_mass: float) -> int:
    """Copies of a batch of ``batch_mass`` [kg] that continuous spraying feeds to spray
    ``spray_mass_kg`` (at least one)."""
    return max(1, math.ceil(c.spray_mass_kg / batch_mass - 1e-9))


#: [-] the share by which a scene's particle capacity exceeds its reference packing's count
CAPACITY_MARGIN = 0.05


def shared_capacity(c, batch_volume: float, n_all: int) -> int:
    """The particle capacity of a scene: the count its settings give with the packing of seed 0
    (every copy the feed sprays), CAPACITY_MARGIN more, in steps of 64, or more where this
    seed's packing needs it.  The field shapes, and with them the compiled kernels in Taichi's
    offline cache, are then shared by the seeds of a setting (their counts differ by 1-2 %); a
    capacity per seed compiled the step kernels anew for most seeds (10-20 s a run)."""
    r, phase = grading(c, batch_volume, np.random.default_rng(0))
    n_ref = len(r)
    if c.spray_mode == "continuous":
        n_ref *= copies_needed(c, float(particle_masses(c, r, phase).sum()))
    return -(-max(n_all, math.ceil((1.0 + CAPACITY_MARGIN) * n_ref)) // 64) * 64
