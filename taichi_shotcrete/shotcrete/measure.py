"""What a spraying run measured: stuck vs rebounded, rebound rate, spray range.

Rules (documented choices; the paper gives none):

* **Stuck**: at the end of the run a particle is stuck if it is connected to the target wall
  through a chain of intact bonds or overlapping contacts (a graph with the wall as one node).
  Everything else that left the nozzle has rebounded: particles removed from the domain
  (flown back, sideways or fallen off), and particles still loose in the air.
* **Sprayed mass** W1 + W2 is the mass that left the nozzle outlet at some time (x > 0, or
  removed); particles that never left it are reported apart (``in_nozzle_kg``); one that
  flew back into the nozzle has rebounded.
* **Late**: a particle that left the nozzle, is not stuck and at the end still flies towards
  the wall (v_x > 0.5 m/s, x < wall - 2 r_max) has not arrived: the run does not wait for
  particles slower than ``late_speed_m_s`` while they are at most ``late_max_fraction`` of
  the batch (the tail of a plug the cone held back; ``stop_rules.arrived``).  Its mass is
  reported apart (``late_kg``) and left out of W1 + W2, as the mass that never left the nozzle.
* **Rebound rate** n = W1 / (W1 + W2), by mass (paper eq. 1), in percent.
* **Spray range**: the diameter of the circle on the wall, centred on the deposit's centre of
  mass, that holds ``range_mass_fraction`` (95 %) of the deposited mass [mm].
* **Exit velocity** (``exit`` in the figures): each particle's velocity when the run first sees
  it past the outlet (once per chunk of 250 steps, a few mm past it at 20 m/s), as its axial
  speed and its divergence, the angle between its velocity and the axis; the mass-weighted
  10th, 50th and 90th percentiles over what left the nozzle.  The jet's speed is set at the
  inlet (``speed_m_s``); what the cone lets through is measured here.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..output.vtk import IN_FLIGHT, IN_NOZZLE, REBOUNDED, STUCK
from .mix import AGGREGATE, MORTAR


def _contacts(sim, snap) -> np.ndarray:
    pairs = sim.nbr.pairs()
    if not len(pairs):
        return pairs
    x, r, act = snap["x"], snap["r"], snap["active"] != 0
    i, j = pairs[:, 0], pairs[:, 1]
    gap = np.linalg.norm(x[j] - x[i], axis=1) - r[i] - r[j]
    return pairs[(gap < 0) & act[i] & act[j]]


def max_overlap_ratio(sim) -> float:
    """Largest overlap over the smaller radius among current particle contacts."""
    snap = sim.state.snapshot()
    c = _contacts(sim, snap)
    if not len(c):
        return 0.0
    x, r = snap["x"], snap["r"]
    i, j = c[:, 0], c[:, 1]
    ov = r[i] + r[j] - np.linalg.norm(x[j] - x[i], axis=1)
    return float((ov / np.minimum(r[i], r[j])).max())


def towards_wall(scene, x: np.ndarray, v: np.ndarray, active: np.ndarray) -> np.ndarray:
    """Particles still flying towards the wall: active, short of it by more than 2 r_max and
    moving at it faster than 0.5 m/s (the scene's "incoming"; past the outlet and not stuck,
    they are in flight, and at the end of a run late)."""
    D = scene.geometry.spray_distance
    return (active != 0) & (x[:, 0] < D - 2 * float(scene.r.max())) & (v[:, 0] > 0.5)


def classify(scene, snap: dict | None = None) -> dict[str, np.ndarray]:
    """Boolean masks ``stuck``, ``rebound`` and ``in_nozzle`` over the scene's particles
    (``snap``: the state's snapshot when the caller already took one)."""
    sim = scene.sim
    snap = sim.state.snapshot() if snap is None else snap
    n = len(snap["x"])
    act = snap["active"] != 0
    x, r = snap["x"], snap["r"]
    wall = scene.wall_index
    sd = scene.geometry.wall_distance(x)
    on_wall = act & (sd < r)
    edges = [_contacts(sim, snap)]
    b = sim.bonds()
    intact = b["state"] == 1
    pp = intact & (b["partner"] >= 0)
    edges.append(np.stack([b["owner"][pp], b["partner"][pp]], axis=1))
    pw = intact & (b["partner"] == -(wall + 1))
    wall_nodes = np.concatenate([np.flatnonzero(on_wall), b["owner"][pw]])
    edges.append(np.stack([wall_nodes, np.full(len(wall_nodes), n)], axis=1))
    e = np.concatenate([q.reshape(-1, 2) for q in edges]).astype(np.int64)
    g = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n + 1, n + 1))
    _, label = connected_components(g, directed=False)
    return split(scene, snap, act & (label[:n] == label[n]))


def split(scene, snap: dict, stuck: np.ndarray) -> dict[str, np.ndarray]:
    """``classify``'s masks from a stuck set already known: ``in_nozzle`` (active, not stuck,
    never left the nozzle) and ``rebound`` (the rest)."""
    act = snap["active"] != 0
    left = getattr(scene, "left_nozzle", None)
    never_left = (snap["x"][:, 0] < 0.0) if left is None else ~left
    in_nozzle = act & ~stuck & never_left
    inserted = getattr(scene, "inserted", None)  # continuous spraying: copies not fed yet are still to come
    if inserted is not None:
        in_nozzle |= ~inserted
    feed = getattr(scene, "feed", None)  # ... and the few particles the feed took out of the pipe
    if feed is not None:
        in_nozzle |= feed.cleared[: len(in_nozzle)]
    return {"stuck": stuck, "rebound": ~stuck & ~in_nozzle, "in_nozzle": in_nozzle}


def spray_range(
    scene, stuck: np.ndarray, masses: np.ndarray, x: np.ndarray | None = None
) -> tuple[float, dict]:
    """Diameter [mm] of the circle holding the chosen mass fraction of the deposit, and the
    radial mass profile (10 mm rings); ``x``: the positions when the caller has them."""
    if not stuck.any():
        return 0.0, {"ring_mm": [], "mass_kg": []}
    x = (scene.sim.state.snapshot()["x"] if x is None else x)[: len(stuck)][stuck]
    m = masses[stuck]
    n = scene.geometry.wall_normal
    t1 = np.array([0.0, 1.0, 0.0])
    t2 = np.cross(n, t1)
    uv = np.stack([x @ t1, x @ t2], axis=1)
    c = (uv * m[:, None]).sum(0) / m.sum()
    rho = np.linalg.norm(uv - c, axis=1)
    order = np.argsort(rho)
    cum = np.cumsum(m[order]) / m.sum()
    k = int(np.searchsorted(cum, scene.cfg.range_mass_fraction))
    r_q = float(rho[order][min(k, len(rho) - 1)])
    edges = np.arange(0.0, rho.max() + 0.01, 0.01)
    hist, _ = np.histogram(rho, bins=edges, weights=m) if len(edges) > 1 else (np.array([m.sum()]), None)
    return 2e3 * r_q, {
        "ring_mm": (1e3 * edges[1:]).round(1).tolist(),
        "mass_kg": hist.tolist(),
        "centre_mm": (1e3 * c).round(2).tolist(),
    }


def pct(num: float, den: float) -> float:
    return float(100.0 * num / den) if den > 0 else float("nan")


def outcome(scene, snap: dict, cls: dict) -> dict[str, np.ndarray]:
    """``classify``'s masks with the late particles split off: ``late`` (left the nozzle, not
    stuck, still flying towards the wall), ``rebound`` without them, and ``sprayed`` (what the
    rebound rate is a share of: neither in the nozzle nor late)."""
    n = len(scene.mass)
    x, v = snap["x"][:n], snap["v"][:n]
    late = cls["rebound"] & (x[:, 0] > 0.0) & towards_wall(scene, x, v, snap["active"][:n])
    return dict(cls, rebound=cls["rebound"] & ~late, late=late, sprayed=~cls["in_nozzle"] & ~late)


def record_exit(exit_v: np.ndarray, new: np.ndarray, snap: dict, n: int) -> np.ndarray:
    """``exit_v`` (n x 2: v_x and the radial speed [m/s], NaN until a particle leaves the
    outlet) with the particles of ``new`` that are still active recorded at ``snap``."""
    if len(exit_v) < n:
        exit_v = np.vstack([exit_v, np.full((n - len(exit_v), 2), np.nan)])
    sel = np.flatnonzero(new[:n] & (snap["active"][:n] != 0))
    if len(sel):
        x, v = snap["x"][sel], snap["v"][sel]
        rho = np.hypot(x[:, 1], x[:, 2])
        vr = np.where(rho > 0.0, (x[:, 1] * v[:, 1] + x[:, 2] * v[:, 2]) / np.maximum(rho, 1e-300), 0.0)
        exit_v[sel] = np.c_[v[:, 0], vr]
    return exit_v


def _weighted_quantile(a: np.ndarray, w: np.ndarray, q: float) -> float:
    order = np.argsort(a)
    cum = np.cumsum(w[order]) / w.sum()
    return float(a[order][min(int(np.searchsorted(cum, q)), len(a) - 1)])


def exit_figures(exit_v: np.ndarray, m: np.ndarray) -> dict | None:
    """The jet's exit speed [m/s] and divergence [deg] (mass-weighted 10/50/90th percentiles)
    over the particles recorded by :func:`record_exit`; None before any left."""
    n = min(len(exit_v), len(m))
    ok = np.isfinite(exit_v[:n, 0])
    if not ok.any():
        return None
    vx, vr, w = exit_v[:n][ok, 0], exit_v[:n][ok, 1], m[:n][ok]
    div = np.degrees(np.arctan2(np.abs(vr), vx))
    out = {"mass_kg": float(w.sum())}
    for q in (10, 50, 90):
        out[f"speed_p{q}_m_s"] = _weighted_quantile(vx, w, q / 100)
        out[f"divergence_p{q}_deg"] = _weighted_quantile(div, w, q / 100)
    return out


def summarize(scene) -> dict:
    """The run's figures: rebound rate, spray range, splits by phase and size."""
    snap = scene.sim.state.snapshot()
    cls = outcome(scene, snap, classify(scene, snap))
    m = scene.mass
    late, sprayed = cls["late"], cls["sprayed"]
    rng_mm, profile = spray_range(scene, cls["stuck"], m, snap["x"])
    out = {
        "rebound_pct": pct(m[cls["rebound"]].sum(), m[sprayed].sum()),
        "spray_range_mm": rng_mm,
        "mass_sprayed_kg": float(m[sprayed].sum()),
        "mass_stuck_kg": float(m[cls["stuck"]].sum()),
        "mass_rebound_kg": float(m[cls["rebound"]].sum()),
        "in_nozzle_kg": float(m[cls["in_nozzle"]].sum()),
        "late_kg": float(m[late].sum()),
        "removed_kg": scene.sim.removed_mass,
        "radial_profile": profile,
        "exit": exit_figures(getattr(scene, "exit_v", np.zeros((0, 2))), m),
    }
    for ph, name in ((MORTAR, "mortar"), (AGGREGATE, "aggregate")):
        sel = (scene.phase == ph) & sprayed
        out[f"rebound_{name}_pct"] = pct(m[sel & cls["rebound"]].sum(), m[sel].sum())
    d = 2e3 * scene.r
    bins = np.unique(np.concatenate([np.floor(d / 2) * 2, [np.floor(d.max() / 2) * 2 + 2]]))
    rows = []
    for lo, hi in zip(bins[:-1], bins[1:]):
        sel = sprayed & (d >= lo) & (d < hi)
        if sel.any():
            rows.append(
                {
                    "d_mm": [float(lo), float(hi)],
                    "sprayed_kg": float(m[sel].sum()),
                    "rebound_pct": pct(m[sel & cls["rebound"]].sum(), m[sel].sum()),
                }
            )
    out["rebound_by_size"] = rows
    return out


def particle_states(scene, snap: dict) -> np.ndarray:
    """State code of every particle for the writers (``output/vtk.py`` ``STATE_NAMES``), from
    :func:`classify`.

    Stuck and in-nozzle come from the classification; of the others, an active particle
    moving towards the wall (v . -n_wall > 0) is in flight, the rest have rebounded.  A
    particle past the outlet (x > 0) that the scene has not yet marked as left counts as in
    flight (the scene updates that mark once per chunk of steps).
    """
    cls = classify(scene)
    n = len(snap["x"])
    out = np.full(n, REBOUNDED, dtype=np.int32)
    towards = snap["v"] @ (-np.asarray(scene.geometry.wall_normal)) > 0.0
    out[towards & ~cls["stuck"]] = IN_FLIGHT
    nozzle = cls["in_nozzle"] & (snap["x"][:, 0] <= 0.0)
    out[nozzle] = IN_NOZZLE
    out[cls["stuck"]] = STUCK
    return out
