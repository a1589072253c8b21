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


class Bracket:
    """The stop rule on the answers (``stop_rule = bracket``): at each check every sprayed
    particle (it left the nozzle) is surely rebounded, surely stuck or undecided, and the run
    stops when the rebound's bracket is at most ``stop_bracket_pp`` wide, the spray range has
    settled and nothing slides, or ``stop_cap_s`` after the arrival.

    * surely rebounded: not joined to the wall and either gone from the domain, moving away from
      the wall faster than 0.5 m/s (alone or in a cluster that flies off together), or free (no
      overlapping contact, no intact bond) below the deposit's lowest point by more than 2 R_max;
    * surely stuck: joined to the wall (``measure.classify``), slower than 0.05 m/s at the last
      three checks and within ``deposit_layer_m`` of the wall;
    * undecided: the others (in flight, sliding, dangling).

    The rebound then lies in [R_lo, R_hi], R_lo = m(rebounded) / m(sprayed), R_hi = R_lo +
    m(undecided) / m(sprayed): whatever happens after the stop can move it only within the
    bracket (a run's ``rebound_bracket_pct``).  The range has settled when the spray range of the
    surely stuck mass differs by at most max(2 mm, 1 %) from the check 20 ms before; nothing
    slides when at most 1 % of the deposit's mass moves down the wall faster than 0.02 m/s.
    """

    SLOW_M_S = 0.05
    SLOW_CHECKS = 3
    AWAY_M_S = 0.5
    SETTLE_S = 0.02
    SLIDE_M_S = 0.02

    def __init__(self, n: int) -> None:
        self.slow = np.zeros(n, dtype=np.int32)
        self.history: list[tuple[float, float]] = []  # (time, range of the surely stuck)
        self.last: dict = {}

    def check(self, scene, snap: dict, stuck: np.ndarray) -> bool:
        """Update with this check's state; True when the run may stop."""
        from . import measure

        c = scene.cfg
        n = len(scene.mass)
        m = scene.mass
        x, v, act = snap["x"][:n], snap["v"][:n], snap["active"][:n] != 0
        cls = measure.split(scene, snap, stuck)
        sprayed = ~cls["in_nozzle"][:n]
        touching = np.zeros(n, dtype=bool)
        pairs = measure._contacts(scene.sim, snap)
        touching[pairs[:, 0]] = touching[pairs[:, 1]] = True
        touching |= act & (scene.geometry.wall_distance(x) < snap["r"][:n])
        b = scene.sim.bonds()
        intact = b["state"] == 1
        touching[b["owner"][intact]] = True
        touching[b["partner"][intact & (b["partner"] >= 0)]] = True
        away = v @ scene.geometry.wall_normal > self.AWAY_M_S
        z_low = x[stuck, 2].min() - 2 * float(scene.r.max()) if stuck.any() else -np.inf
        fallen = x[:, 2] < z_low
        # not joined to the wall and leaving it (a cluster flying off together included), fallen
        # below the deposit with nothing holding it, or gone from the domain
        rebounded = sprayed & ~stuck & (~act | away | (~touching & fallen))
        speed = np.linalg.norm(v, axis=1)
        self.slow = np.where(stuck & (speed < self.SLOW_M_S), self.slow + 1, 0)
        sure_stuck = stuck & (self.slow >= self.SLOW_CHECKS)
        sure_stuck &= np.abs(scene.geometry.wall_distance(x)) < c.deposit_layer_m
        undecided = sprayed & ~rebounded & ~sure_stuck
        total = m[sprayed].sum()
        lo = float(m[rebounded].sum() / total) if total > 0 else 0.0
        hi = lo + (float(m[undecided].sum() / total) if total > 0 else 0.0)
        t = float(scene.sim.time)
        s_now, _ = measure.spray_range(scene, sure_stuck, m, snap["x"])
        self.history.append((t, s_now))
        past = [s for tt, s in self.history if tt <= t - self.SETTLE_S + 1e-12]
        settled = bool(past) and abs(s_now - past[-1]) <= max(2.0, 0.01 * s_now)
        deposit = m[stuck].sum()
        sliding = float(m[stuck & (v[:, 2] < -self.SLIDE_M_S)].sum() / deposit) if deposit > 0 else 0.0
        self.last = {
            "lo_pct": 100 * lo,
            "hi_pct": 100 * hi,
            "range_mm": s_now,
            "settled": settled,
            "sliding": sliding,
        }
        return (hi - lo) * 100 <= c.stop_bracket_pp and settled and sliding <= 0.01
