"""Continuous spraying (``spray_mode = continuous``): the relaxed batch fed again and again at
the inlet at a mass flow rate, so that the deposit grows into a layer.

The first batch is the scene's own (placed, relaxed, launched at t = 0).  Copies of it are fed
at ``feed_rate_kg_s`` until ``spray_mass_kg`` is sprayed: copy k enters at k m_batch /
``feed_rate_kg_s``, its particles at the relaxed batch's positions turned by a random angle about
the jet axis (so that copies do not repeat one packing), launched as the batch was
(``effect_settings.launch_velocities``, with the copy's own seed).  A copy waits, chunk by chunk,
while anything of an earlier one still lies in the stretch of pipe it enters (``feed_wait =
pipe``; what the cone holds back is then hit at the launch speed) or anywhere in the nozzle
(``nozzle``: pipe and cone); once what lies there is at most ``feed_clear_fraction`` of a
batch's mass (a few stones jammed against the cone, which would otherwise stop the feed for
good), those particles
are taken out of the simulation and counted as never having left the nozzle (``cleared``), and
the copy enters.  Until it enters a copy is inactive and counts as still in the nozzle.

At every stuck check the run records the cumulative sprayed, rebounded and stuck mass and the
layer's thickness (``rebound_curve`` in the run's figures): the rebound of the first batch, on
the bare wall, and the rebound of the later sprayed mass, onto the growing layer, are both read
from it.  The layer's mean thickness is the stuck mass within 50 mm of the deposit's centre over
that disc's area and the deposit's bulk density (the mix's solids at the batch's porosity)
(``layer_mm``), and the same within 50 mm of where the jet axis meets the wall
(``layer_axis_mm``: where the deposit's centre wanders, this stays on the spot aimed at).
Over that disc the deposit's height (``height_axis_mm``) and solid fraction
(``solid_fraction_axis``, :func:`deposit_height`) say whether the layer is compacted, as sprayed
concrete is, or a loose heap: the layer's thickness is what the mass would make at the mix's
bulk density, the height what it makes.
"""

from __future__ import annotations

import math

import numpy as np

from .mix import copies_needed

CENTRAL_RADIUS_M = 0.05


def deposit_height(wall_distance: np.ndarray, r: np.ndarray) -> tuple[float, float]:
    """The deposit's height over a disc of the wall and its solid fraction, from the stuck
    particles over the disc (their centres' distances from the wall and radii [m]).

    The height is the 95th percentile of the particles' outer surfaces (distance + radius), so
    that one stone standing out does not set it; the solid fraction is the particles' volume
    over the disc's area times that height.  Sprayed concrete in place has about 1 - porosity
    (0.8 at the paper's 0.2, the paste filling the voids); rigid spheres of the mix pack to
    about 0.6-0.7; a loose heap of particles that stuck where they first touched has much less.
    """
    top = float(np.percentile(wall_distance + r, 95))
    if top <= 0.0:
        return 0.0, float("nan")
    vol = float((4.0 / 3.0 * math.pi * r**3).sum())
    return top, vol / (math.pi * CENTRAL_RADIUS_M**2 * top)


#: a run has lost its deposit when more than this share of the most the wall held fell off
FELL_OFF_SHARE = 0.1


def deposit_loss(figures: dict) -> dict:
    """The most mass the wall held (``peak_stuck_kg`` at ``peak_stuck_s``) and how much of it
    was lost by the curve's last point (``fell_off_kg``), from a run's ``continuous`` summary:
    its keys, or its ``rebound_curve`` for a run stored before they existed; {} without a curve
    (batch spraying)."""
    if "fell_off_kg" in figures:
        return {k: figures[k] for k in ("peak_stuck_kg", "peak_stuck_s", "fell_off_kg")}
    pts = [p for p in figures.get("rebound_curve") or [] if p["sprayed_kg"] > 0]
    if not pts:
        return {}
    peak = max(pts, key=lambda p: p["stuck_kg"])
    return {
        "peak_stuck_kg": peak["stuck_kg"],
        "peak_stuck_s": peak["time_s"],
        "fell_off_kg": max(peak["stuck_kg"] - pts[-1]["stuck_kg"], 0.0),
    }


def fell_off(figures: dict) -> bool:
    """Whether a run's deposit fell off the wall: more than ``FELL_OFF_SHARE`` of the most the
    wall held was lost (``figures``: a run's ``continuous`` summary or a row with
    ``deposit_loss``'s keys); False for batch spraying."""
    loss = deposit_loss(figures)
    return bool(loss) and loss["fell_off_kg"] > FELL_OFF_SHARE * loss["peak_stuck_kg"]


class Feed:
    """The copies of a scene's batch still to feed (module docstring)."""

    def __init__(self, scene, n_batch: int) -> None:
        c = scene.cfg
        self.n_batch = n_batch
        self.batch_mass = float(scene.mass[:n_batch].sum())
        self.copies = copies_needed(c, self.batch_mass)
        self.period = self.batch_mass / c.feed_rate_kg_s
        self.next = 1  # the next copy to feed
        self.fed_at = [0.0]
        self.delays = 0
        self.clear_fraction = c.feed_clear_fraction
        self.cleared_kg = 0.0
        self.curve: list[dict] = []
        rho = c.mortar_fraction * c.mortar_density + (1 - c.mortar_fraction) * c.aggregate_density
        self.bulk_density = rho * (1.0 - c.porosity)
        self.cleared = np.zeros(self.capacity, dtype=bool)  # particles taken out of the pipe

    @property
    def capacity(self) -> int:
        return self.copies * self.n_batch

    @property
    def done(self) -> bool:
        return self.next >= self.copies

    @property
    def last_time(self) -> float:
        """When the last copy enters (planned)."""
        return (self.copies - 1) * self.period

    def add_copies(self, scene, template_x: np.ndarray, template_active: np.ndarray) -> None:
        """Add the copies' particles to the simulation, inactive (after the relaxation)."""
        n = self.n_batch
        sim = scene.sim
        for _ in range(1, self.copies):
            for ph, name in enumerate(("mortar", "aggregate")):
                sel = scene.phase[:n] == ph
                if sel.any():
                    sim.add_particles(template_x[sel], scene.r[:n][sel], name)
        total = self.copies * n
        act = sim.state.active.to_numpy()
        act[n:total] = 0
        sim.state.active.from_numpy(act)
        scene.r = np.tile(scene.r[:n], self.copies)
        scene.phase = np.tile(scene.phase[:n], self.copies)
        scene.mass = sim.state.m.to_numpy()[:total].astype(float)
        scene.left_nozzle = np.concatenate([scene.left_nozzle[:n], np.zeros(total - n, dtype=bool)])
        scene.inserted = np.zeros(total, dtype=bool)
        scene.inserted[:n] = True
        self.template_x = np.array(template_x)
        self.template_active = np.array(template_active, dtype=bool)
        # the particles are added mortar first per copy: the index order of each copy is the template's
        order = np.argsort(scene.phase[:n], kind="stable")
        if not np.array_equal(order, np.arange(n)):
            raise RuntimeError("feed: the batch must be stored mortar first")

    def feed_due(self, scene) -> int:
        """Feed the copies whose time has come (at a chunk boundary); returns how many."""
        sim = scene.sim
        fed = 0
        while not self.done and sim.time >= self.next * self.period - 1e-12:
            n = self.n_batch
            snap_x = sim.state.x.to_numpy()
            act = sim.state.active.to_numpy()
            g = scene.geometry
            end = g.x_cone if scene.cfg.feed_wait == "pipe" else 0.0  # the pipe, or pipe and cone
            # what has left the nozzle and flown back beside it is not in the pipe
            busy = (act[: len(scene.r)] != 0) & (snap_x[: len(scene.r), 0] < end) & scene.inserted
            busy &= ~scene.left_nozzle
            if busy.any():  # an earlier copy still fills the stretch it would enter
                left = float(scene.mass[busy].sum())
                if left > self.clear_fraction * self.batch_mass:
                    self.delays += 1
                    break
                act[: len(scene.r)][busy] = 0  # a few jammed particles: taken out, never sprayed
                self.cleared[busy] = True
                self.cleared_kg += left
            k = self.next
            sl = slice(k * n, (k + 1) * n)
            rng = np.random.default_rng([scene.seed, 101, k])
            th = rng.uniform(0, 2 * math.pi)
            rot = np.array([[1, 0, 0], [0, math.cos(th), -math.sin(th)], [0, math.sin(th), math.cos(th)]])
            from .effect_settings import launch_velocities

            v = launch_velocities(scene.cfg, n, scene.seed * 1000 + k) @ rot.T
            snap_x[sl] = self.template_x @ rot.T
            sim.state.x.from_numpy(snap_x)
            vv = sim.state.v.to_numpy()
            vv[sl] = v
            sim.state.v.from_numpy(vv)
            ww = sim.state.w.to_numpy()
            ww[sl] = 0.0
            sim.state.w.from_numpy(ww)
            act[sl] = self.template_active.astype(act.dtype)
            sim.state.active.from_numpy(act)
            scene.inserted[sl] = True
            sim.rebuild[None] = 1
            self.fed_at.append(float(sim.time))
            self.next += 1
            fed += 1
        return fed

    def state(self) -> dict:
        """What a checkpoint keeps of the feed."""
        return {
            "next": self.next,
            "fed_at": self.fed_at,
            "delays": self.delays,
            "curve": self.curve,
            "cleared": np.flatnonzero(self.cleared).tolist(),
            "cleared_kg": self.cleared_kg,
        }

    def restore(self, st: dict) -> None:
        self.next, self.fed_at, self.delays = int(st["next"]), list(st["fed_at"]), int(st["delays"])
        self.curve = list(st["curve"])
        self.cleared[:] = False
        self.cleared[np.asarray(st.get("cleared", []), dtype=np.int64)] = True
        self.cleared_kg = float(st.get("cleared_kg", 0.0))

    def record(self, scene, snap: dict, stuck: np.ndarray) -> None:
        """One point of the rebound curve (module docstring)."""
        from . import measure

        m = scene.mass
        cls = measure.outcome(scene, snap, measure.split(scene, snap, stuck))
        sprayed = float(m[cls["sprayed"]].sum())
        rebound = float(m[cls["rebound"]].sum())
        stuck_kg = float(m[stuck].sum())
        layer = layer_axis = height = 0.0
        solid = float("nan")
        if stuck.any():
            x = snap["x"][: len(m)][stuck]
            g = scene.geometry
            t1 = np.array([0.0, 1.0, 0.0])
            t2 = np.cross(g.wall_normal, t1)
            uv = np.stack([x @ t1, x @ t2], axis=1)
            disc = self.bulk_density * math.pi * CENTRAL_RADIUS_M**2
            cen = (uv * m[stuck][:, None]).sum(0) / m[stuck].sum()
            near = np.linalg.norm(uv - cen, axis=1) < CENTRAL_RADIUS_M
            layer = float(m[stuck][near].sum() / disc)
            # on the jet axis (it meets the wall at the wall point): where the deposit's centroid
            # wanders (a mound growing sideways) this stays on the spot the nozzle aims at
            axis = np.array([g.wall_point @ t1, g.wall_point @ t2])
            on_axis = np.linalg.norm(uv - axis, axis=1) < CENTRAL_RADIUS_M
            layer_axis = float(m[stuck][on_axis].sum() / disc)
            if on_axis.any():
                height, solid = deposit_height(
                    g.wall_distance(x[on_axis]), snap["r"][: len(m)][stuck][on_axis]
                )
        self.curve.append(
            {
                "time_s": float(scene.sim.time),
                "sprayed_kg": sprayed,
                "rebound_kg": rebound,
                "stuck_kg": stuck_kg,
                "layer_mm": 1e3 * layer,
                "layer_axis_mm": 1e3 * layer_axis,
                "height_axis_mm": 1e3 * height,
                "solid_fraction_axis": solid,
                "rebound_pct": 100 * rebound / sprayed if sprayed > 0 else float("nan"),
            }
        )

    def summary(self) -> dict:
        """The curve and two rebounds: of the first batch alone (the bare wall) and of the mass
        sprayed after half the spray (onto the layer), from the curve's points; the most mass the
        wall held (``peak_stuck_kg`` at ``peak_stuck_s``) and how much of it was lost by the
        last point (``fell_off_kg``: a deposit falling off counts as rebound, as on site)."""
        out = {
            "copies": self.copies,
            "batch_kg": self.batch_mass,
            "feed_period_s": self.period,
            "fed_at_s": self.fed_at,
            "delays": self.delays,
            "cleared_kg": self.cleared_kg,
            "rebound_curve": self.curve,
        }
        pts = [p for p in self.curve if p["sprayed_kg"] > 0]
        if pts:
            last = pts[-1]
            half = next((p for p in pts if p["sprayed_kg"] >= 0.5 * last["sprayed_kg"]), pts[0])
            ds = last["sprayed_kg"] - half["sprayed_kg"]
            out["rebound_later_half_pct"] = (
                100 * (last["rebound_kg"] - half["rebound_kg"]) / ds if ds > 0 else None
            )
            first = [p for p in pts if p["sprayed_kg"] <= 1.01 * self.batch_mass]
            out["rebound_first_batch_pct"] = first[-1]["rebound_pct"] if first else None
            out["layer_mm"] = last["layer_mm"]
            out["layer_axis_mm"] = last["layer_axis_mm"]
            for k in ("height_axis_mm", "solid_fraction_axis"):  # points stored before lack them
                if k in last:
                    out[k] = last[k]
            # a deposit that falls off the wall (sloughing) shows as stuck mass lost after its peak
            out |= deposit_loss(out)
        return out
