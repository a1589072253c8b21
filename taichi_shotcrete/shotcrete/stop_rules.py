"""When a spraying run has arrived and when its deposit is at rest: the run loop's stop rules
(``scene.SprayScene.run``; the whole order of a run is in ``docs/scene.md``)."""

from __future__ import annotations

import math

import numpy as np

from .settings import SprayConfig


def arrived(
    mass: np.ndarray,
    in_flight: np.ndarray,
    vx: np.ndarray,
    c: SprayConfig,
    in_nozzle: np.ndarray | None = None,
) -> bool:
    """Has the batch arrived?  True when the particles flying towards the wall at
    ``late_speed_m_s`` or faster hold under 0.5 % of the batch mass and the slower ones at most
    ``late_max_fraction`` of it.  Material still in the nozzle (``in_nozzle``) counts as slow
    when it moves on (mass-weighted mean v_x above 0.5 m/s): a plug the cone holds back and
    then lets go is still to come; a plug at rest is not."""
    total = mass.sum()
    fast = in_flight & (vx >= c.late_speed_m_s)
    slow = mass[in_flight & ~fast].sum()
    if in_nozzle is not None and in_nozzle.any():
        m = mass[in_nozzle]
        if float((m * vx[in_nozzle]).sum() / m.sum()) > 0.5:
            slow += m.sum()
    return bool(mass[fast].sum() < 0.005 * total and slow <= c.late_max_fraction * total)


def deposit_at_rest(mass: np.ndarray, v: np.ndarray, c: SprayConfig) -> bool:
    """Is the deposit (the stuck particles' masses and velocities) at rest?  Its mass-weighted
    median speed is below ``rest_speed_m_s`` (not the largest speed: a bonded ball rattles
    undamped in the deposit for long after it has settled) and its centre of mass moves slower
    than ``rest_com_speed_m_s`` plus median / sqrt(N_eff), N_eff = (sum m)^2 / sum m^2 (a part
    of the layer sliding down the wall moves the centre of mass; rattling in all directions
    moves it by about median / sqrt(N_eff) only, which for a deposit of a few balls is not
    small)."""
    median, com = deposit_speeds(mass, v)
    n_eff = mass.sum() ** 2 / (mass**2).sum()
    return bool(median < c.rest_speed_m_s and com < c.rest_com_speed_m_s + median / math.sqrt(n_eff))


def deposit_speeds(mass: np.ndarray, v: np.ndarray) -> tuple[float, float]:
    """The deposit's mass-weighted median speed and its centre of mass's speed [m/s]."""
    speed = np.linalg.norm(v, axis=1)
    o = np.argsort(speed)
    median = float(speed[o][min(len(o) - 1, int(np.searchsorted(np.cumsum(mass[o]) / mass.sum(), 0.5)))])
    return median, float(np.linalg.norm((mass[:, None] * v).sum(0)) / mass.sum())
