"""The spraying scene: mix in the pipe, relaxation, jet through the nozzle, target wall.

Order of a run (``docs/scene.md`` says it in full; the physics is ``docs/physics.md`` §4):

1. grading and random placement of the batch in the inlet pipe (overlaps allowed; ``mix.py``,
   geometry ``geometry.py``);
2. relaxation: ``relax_cycles`` cycles without gravity, velocities zeroed every
   ``relax_zero_every`` cycles, no bonds forming; the batch may expand along the pipe
   (a back plate closes the pipe's upstream end);
3. the jet: every particle gets ``speed_m_s`` along +x, gravity (-z) is switched on, and
   bonds now form on contact for the pairs of Table 6 (mortar-mortar, aggregate-mortar,
   mortar-wall) between particles that have left the nozzle outlet (``bond_in_nozzle``
   lets them bond inside too).  The nozzle is its own material ("nozzle": the wall's linear
   contact, no bonds); the contact table of each stage is ``contacts.py``'s;
4. run until nothing moves towards the wall any more and the deposit is at rest
   (``stop_rules.py``: ``arrived``, then ``settle_s`` more, then ``deposit_at_rest`` with the
   stuck set unchanged over a chunk of 250 steps), or ``max_time_s``.  With
   ``rest_local_damping`` > 0, from ``settle_s`` after the arrival on, mortar and aggregate
   carry that PFC local damping; with ``deposit_local_damping`` > 0 (0.7 by default) the
   stuck particles alone carry that damping once stuck for ``deposit_damping_delay_s`` (2 ms)
   and within ``deposit_layer_m`` (0.1 m) of the wall (updated every 8 chunks), the jet stays
   undamped;
5. measure (``measure.py``).
"""

from __future__ import annotations

import math
import os
import time

import numpy as np

from .. import runtime
from ..effects import Gravity
from ..output.trace import TraceWriter
from ..simulation import Simulation
from ..walls import Cone, Plane
from . import measure
from .contacts import scene_contact_table
from .deposit_sleep import sleep_deposit
from .effect_settings import air_jet_on, launch_velocities, make_air_jet
from .feed import Feed
from .geometry import NOZZLE_WALL_M, SprayGeometry
from .mix import (
    AGGREGATE,
    MORTAR,
    grading,
    particle_masses,
    place_in_cylinder,
    shared_capacity,
    solid_fractions,
)
from .progress import progress_bar, show_progress
from .scene_outputs import SceneOutputs
from .settings import SprayConfig
from .stop_rules import Bracket, arrived, deposit_at_rest

SIDE_M = 0.6  # domain half width across the jet [m]; particles beyond are removed (rebound)
GENERATION_GAP = (
    0.05  # bond_formation = generation: pairs closer than this x the smallest radius bond at launch
)
CHUNK = 250  # steps between the run loop's looks at the state
STUCK_EVERY = 8  # chunks between stuck checks before the rest rule is checked
GRAVITY_M_S2 = 9.8  # switched on at the launch, along -z

TRACE_COLUMNS = (
    "time_s",
    "steps",
    "wall_s",
    "arrived",
    "rebound_pct",
    "spray_range_mm",
    "stuck_kg",
    "sprayed_kg",
    "deposit_median_speed_m_s",
    "deposit_com_speed_m_s",
    "damped_kg",
)


class SprayScene(SceneOutputs):
    """Builds and runs one spraying simulation for a :class:`SprayConfig` and a seed."""

    def __init__(self, cfg: SprayConfig, seed: int = 0) -> None:
        self.cfg = cfg.validate()
        self.seed = int(seed)
        self.launched = False  # launch() sets it; run() then sprays without relaxing again
        rng = np.random.default_rng(self.seed)
        c = self.cfg
        r_in = c.pipe_radius_mm / 1e3
        # batch: porosity fixes the solids' volume of the nominal batch; random balls cannot
        # pack at 80 %, so they are placed over the pipe length they fill at place_solid_fraction
        self.batch_volume = math.pi * r_in**2 * c.batch_length_m
        r, phase = grading(c, self.batch_volume, rng)
        self.geometry = g = SprayGeometry.of(c, float((4.0 / 3.0 * math.pi * r**3).sum()))
        x = place_in_cylinder(r, *g.x_place, r_in, rng)
        self.fractions = solid_fractions(r, phase, self.batch_volume)
        order = np.argsort(phase, kind="stable")  # mortar first, then aggregate
        self.r, self.phase, x = r[order], phase[order], x[order]
        # the domain's ends are rounded (to 0.1 m) and the capacity is the setting's, not the
        # seed's (shared_capacity), so that runs share field shapes, and with them compiled kernels
        lo = (math.floor((g.x_pipe - 0.01) * 10) / 10, -SIDE_M, -SIDE_M)
        hi = (math.ceil((g.spray_distance + 0.05) * 10) / 10, SIDE_M, SIDE_M)
        rmin = min(c.mortar_radius_mm[0], c.aggregate_range_mm[0] / 2) / 1e3
        rmax = max(c.mortar_radius_mm[1], c.aggregate_range_mm[1] / 2) / 1e3
        self.mass = particle_masses(c, self.r, self.phase)
        self.feed = Feed(self, len(self.r)) if c.spray_mode == "continuous" else None
        n_all = self.feed.capacity if self.feed is not None else len(self.r)
        self.sim = Simulation(
            scene_contact_table(c, "relax"),
            (lo, hi),
            capacity=shared_capacity(c, self.batch_volume, n_all),
            radius_range=(rmin, rmax),
            max_neighbors=48,
            max_walls=4,
            max_bonds=40,
            dt_safety=c.dt_safety,
            sleep=c.sleep_speed_m_s > 0.0,
            keep_force=c.sleep_speed_m_s > 0.0 and c.sleep_force_ratio > 0.0,  # the balance test
        )
        if c.sleep_speed_m_s > 0.0:
            self.sim.set_wake_speed(c.wake_speed_m_s)
        # the nozzle is a shell NOZZLE_WALL_M thick (geometry.py): a ball flying back past it
        # bounces off its outside; the back plate is a disc that closes the pipe
        t = NOZZLE_WALL_M
        self.sim.add_wall(
            Plane((g.x_pipe, 0, 0), (1, 0, 0), "nozzle", display_size=2 * r_in, radius=r_in + t)
        )
        self.sim.add_wall(Cone((g.x_pipe, 0, 0), (1, 0, 0), r_in, r_in, g.pipe_len, "nozzle", thickness=t))
        self.sim.add_wall(Cone((g.x_cone, 0, 0), (1, 0, 0), r_in, g.r_out, g.cone_len, "nozzle", thickness=t))
        self.wall_index = self.sim.add_wall(
            Plane(tuple(g.wall_point), tuple(g.wall_normal), "wall", display_size=1.0)
        )
        self.gravity = Gravity((0, 0, 0))
        self.sim.add_force(self.gravity)
        self.air_jet = make_air_jet(c)  # always present, u0 = 0 until launch: no recompiling
        self.sim.add_force(self.air_jet)
        for ph, name in enumerate(("mortar", "aggregate")):
            sel = self.phase == ph
            self.sim.add_particles(x[sel], self.r[sel], name)
        self.mass = self.sim.state.m.to_numpy()[: len(self.r)].astype(float)
        self.left_nozzle = np.zeros(len(self.r), dtype=bool)
        self.exit_v = np.zeros((0, 2))  # (v_x, v_radial) as each particle left the outlet [m/s]
        self.inserted: np.ndarray | None = None  # continuous spraying: which particles have been fed
        self.mass_removed_before_launch = 0.0  # ever beyond the outlet (x > 0)
        self.relax_report: dict = {}
        self.timings: dict = {}
        self._stuck_since: np.ndarray | None = None  # the deposit damping's clock
        self.deposit_damped: np.ndarray | None = None
        self.bracket: Bracket | None = None  # stop_rule = bracket

    @property
    def wall_normal(self) -> np.ndarray:
        return self.geometry.wall_normal

    @property
    def table(self):
        """The contact table the simulation runs with now (``contacts.py``, this stage's)."""
        return self.sim.materials

    # ------------------------------------------------------------------ phases
    def relax(self) -> dict:
        """The paper's relaxation: cycles with velocities zeroed every few cycles."""
        c = self.cfg
        t0 = time.perf_counter()
        sim = self.sim
        sim.prepare()
        dt_run = float(sim.dt[None])
        # the random packing starts with large overlaps: relax with a small time step so no
        # ball is shot through the pipe wall before the velocities are zeroed
        sim.set_dt(0.5 * sim.critical_dt()[0])
        done = 0
        target = c.relax_cycles
        while True:
            while done < target:
                k = min(c.relax_zero_every, target - done)
                sim.step(k)
                sim.state.v.fill(0)
                sim.state.w.fill(0)
                done += k
            # go on until the overlaps are below the bound (at most 5x the cycles asked for)
            if measure.max_overlap_ratio(sim) <= c.relax_max_overlap or done >= 5 * c.relax_cycles:
                break
            target = done + 500
        sim.set_dt(dt_run)
        sim.time = 0.0
        sim.steps = 0
        # a ball that left the pipe during relaxation is taken out of the batch (reported)
        n = len(self.r)
        snap = sim.state.snapshot()
        rho = np.hypot(snap["x"][:n, 1], snap["x"][:n, 2])
        escaped = (snap["active"][:n] != 0) & (
            (rho > self.geometry.r_in) | (snap["x"][:n, 0] < self.geometry.x_pipe)
        )
        if escaped.any():
            act = sim.state.active.to_numpy()
            act[np.flatnonzero(escaped)] = 0
            sim.state.active.from_numpy(act)
            self.mass_removed_before_launch = float(self.mass[escaped].sum())
        ov = measure.max_overlap_ratio(sim)
        self.relax_report = {
            "cycles": done,
            "max_overlap_over_rmin": ov,
            "bound": c.relax_max_overlap,
            "within_bound": bool(ov <= c.relax_max_overlap),
            "removed": sim.removed_count,
            "escaped_pipe": int(escaped.sum()),
        }
        self.timings["relax_s"] = time.perf_counter() - t0
        return self.relax_report

    def _add_feed(self) -> None:
        """Continuous spraying: the relaxed batch's copies, added inactive (``feed.py``)."""
        if self.feed is not None and self.inserted is None:
            n = self.feed.n_batch
            snap = self.sim.state.snapshot()
            self.feed.add_copies(self, snap["x"][:n], snap["active"][:n] != 0)

    def launch(self) -> None:
        """Start the jet: uniform speed along the axis, gravity on, bonds forming; the
        candidate effects (air jet, angle-coupled exit speed and divergence) switch on here
        when set (``effect_settings.py``).  PFC local damping is not Galilean invariant: in
        flight it brakes every particle whose unbalanced force fluctuates (bonded clusters), so
        the jet has its own value (``spray_local_damping``)."""
        n = self.feed.n_batch if self.feed is not None else len(self.r)
        v = launch_velocities(self.cfg, n, self.seed)  # speed_m_s along +x unless angle-coupled
        self.sim.state.v.from_numpy(np.vstack([v, np.zeros((self.sim.state.capacity - n, 3))]))
        self.gravity.set((0, 0, -GRAVITY_M_S2))
        air_jet_on(self.air_jet, self.cfg)
        self._add_feed()
        self.sim.set_materials(scene_contact_table(self.cfg, "spray"))
        if self.cfg.bond_formation == "generation":
            self._bond_the_batch()
        self._update_bondable()
        self.launched = True

    def _bond_the_batch(self) -> None:
        """``bond_formation = generation``: every pair of the relaxed batch that bonds (Table 6)
        and is closer than ``GENERATION_GAP`` x the smallest radius is bonded once, before the
        jet leaves (PFC's ``contact method bond gap``); the nozzle does not bond."""
        n = len(self.r)
        flag = np.zeros(self.sim.state.capacity, dtype=np.int32)
        flag[:n] = 1
        self.sim.state.bondable.from_numpy(flag)
        self.generation_bonds = self.sim.install_bonds(-math.inf, GENERATION_GAP * float(self.r.min()))

    def relaunch_from_checkpoint(self) -> None:
        """Prepare and launch a scene whose state a checkpoint is about to overwrite (the
        relaxation is in the checkpoint)."""
        self.sim.prepare()
        self.launch()

    def _damp_deposit(self, stuck: np.ndarray, x: np.ndarray | None = None, snap: dict | None = None) -> None:
        """``deposit_local_damping`` > 0: PFC local damping on the particles of the deposit
        (``measure.classify``'s stuck set: held by the wall through contacts and bonds) that
        have been stuck at every check for at least ``deposit_damping_delay_s`` and lie
        within ``deposit_layer_m`` of the wall (``x``: positions); none on the others (they
        keep their material's ``spray_local_damping``).  The layer leaves a bonded rope that
        still reaches out from the wall towards the nozzle free to fall or fold onto the
        wall (damped, it froze 0.4 m long in mid-air).  The delay keeps a particle that merely
        bounces off the wall or the deposit undamped: a single contact lasts pi sqrt(m/k) =
        0.07 ms (15 mm stone on the wall, kn 1e7 N/m) to 0.2 ms (on mortar, 1e6 N/m), against a
        default delay of 2 ms.  Updated where the stuck set is computed: every 8 chunks (2000
        steps) from the earliest arrival on, every chunk once the rest rule is checked.  The
        stuck-since times are saved with a checkpoint (``checkpoint_state``), so a resumed run
        damps what the uninterrupted one damps."""
        a = self.cfg.deposit_local_damping
        if a <= 0.0:
            return
        now = float(self.sim.time)
        since = self._stuck_since
        if since is None or len(since) != len(stuck):
            since = np.full(len(stuck), np.inf)
        since = np.where(stuck, np.minimum(since, now), np.inf)
        self._stuck_since = since
        on = stuck & (now - since >= self.cfg.deposit_damping_delay_s)
        if x is not None:
            on &= np.abs(self.geometry.wall_distance(x[: len(stuck)])) < self.cfg.deposit_layer_m
        self.deposit_damped = on  # read by the trace
        full = np.full(self.sim.state.capacity, -1.0)
        full[: len(stuck)][on] = a
        self.sim.state.alpha_p.from_numpy(full.astype(runtime.np_real()))
        if self.cfg.sleep_speed_m_s > 0.0 and snap is not None:
            self._sleep_deposit(on, snap)

    def _sleep_deposit(self, on: np.ndarray, snap: dict) -> None:
        """``sleep_speed_m_s`` > 0: the damped deposit's calm particles (``on``) sleep
        (``deposit_sleep.py``): the cost of a long spray then grows with what still moves."""
        sleep_deposit(self.cfg, self.sim, self.mass, on, snap, STUCK_EVERY * CHUNK, GRAVITY_M_S2)

    def _update_bondable(self, snap: dict | None = None) -> None:
        """Bonds form only between particles that have left the nozzle (unless
        ``bond_in_nozzle``): inside, the pumped concrete is sheared apart by the air.  With the
        candidate ``bond_zone_fraction`` f < 1 (bonds on impact) only particles whose centre
        lies within the last f of the spray distance D before the wall, x > D (1 - f), may form
        new bonds; bonds already formed are kept wherever their particles go."""
        n = len(self.r)
        snap = snap if snap is not None else self.sim.state.snapshot()
        self.track(snap)
        c = self.cfg
        if c.bond_in_nozzle and c.bond_zone_fraction >= 1.0:
            return
        x = snap["x"][:n, 0]
        flag = np.zeros(self.sim.state.capacity, dtype=np.int32)
        ok = np.ones(n, dtype=bool) if c.bond_in_nozzle else x > 0.0
        if c.bond_zone_fraction < 1.0:
            ok &= x > c.spray_distance_m * (1.0 - c.bond_zone_fraction)
        flag[:n] = ok
        self.sim.state.bondable.from_numpy(flag)

    def track(self, snap: dict | None = None) -> None:
        """Remember which particles have left the nozzle, and their velocity as they did
        (``exit_v``, ``measure.record_exit``; called every chunk of steps)."""
        n = len(self.r)
        snap = snap if snap is not None else self.sim.state.snapshot()
        left = (snap["x"][:n, 0] > 0.0) | (snap["active"][:n] == 0)
        if self.feed is not None:
            left &= ~self.feed.cleared[:n]  # taken out of the pipe by the feed: never left it
        left = left if self.inserted is None else left & self.inserted
        self.exit_v = measure.record_exit(self.exit_v, left & ~self.left_nozzle, snap, n)
        self.left_nozzle |= left

    # ------------------------------------------------------------------ the run loop
    def run(
        self,
        progress: bool = False,
        frames_dir: str | None = None,
        frame_every_s: float = 0.02,
        output=None,
        trace_csv: str | None = None,
        log=None,
    ) -> dict:
        """Relax, launch and spray (a scene already launched, by hand or from a checkpoint,
        just sprays); returns the run's measured figures.  With ``frames_dir``, a side and
        front view is drawn every ``frame_every_s`` of simulated time.  With ``trace_csv``,
        the figures the run would report if it stopped now are written to that CSV at every
        stuck check from the earliest possible arrival on (``TRACE_COLUMNS``; a row is flushed
        as it is written, so a killed run leaves its trace so far).  ``output``: the run's
        writers (``output/run.py`` ``RunOutputs``), or None.  ``log``: a
        ``progress.ProgressLog`` for runs without the bar."""
        t_start = time.perf_counter()
        resumed = output.resume(self) if output is not None else None
        if resumed is None and not self.launched:
            self.relax()
            self.launch()
        if output is not None:
            output.started(self)
        c = self.cfg
        sim = self.sim
        t_arrive_min = (c.spray_distance_m - self.geometry.x_pipe) / c.speed_m_s
        if self.feed is not None:
            t_arrive_min += self.feed.last_time
        bar = progress_bar(c.max_time_s) if progress else None
        t0 = time.perf_counter()
        loop = {"arrived_at": None, "next_frame": 0.0, "n_frames": 0, "last_stuck": None}
        if resumed is not None:  # the loop state saved with the checkpoint
            loop.update(resumed)
            loop["last_stuck"] = tuple(loop["last_stuck"]) if loop.get("last_stuck") is not None else None
        stop_reason = "max_time_s"
        damped = False  # rest_local_damping switched on (after the arrival and settle_s)
        if frames_dir:
            os.makedirs(frames_dir, exist_ok=True)
        tracer = TraceWriter(trace_csv, TRACE_COLUMNS, append=resumed is not None) if trace_csv else None
        while sim.time < c.max_time_s:
            if output is not None:  # a chunk boundary: checkpoints are taken here
                output.chunk(self, dict(loop))
            if self.feed is not None and self.feed.feed_due(self):
                self._update_bondable()
            sim.step(CHUNK)
            snap = sim.state.snapshot()
            self._update_bondable(snap)
            if c.bond_formation == "impact":  # a piece whose bonds broke is no longer part of the deposit
                sim.bond_store.refresh_anchored(len(self.r))
            if frames_dir and sim.time >= loop["next_frame"]:
                self._draw(os.path.join(frames_dir, f"frame_{loop['n_frames']:04d}.png"))
                loop["n_frames"] += 1
                loop["next_frame"] += frame_every_s
            act = snap["active"] != 0
            xs, vs = snap["x"], snap["v"]
            incoming = measure.towards_wall(self, xs, vs, act)
            if bar is not None:
                show_progress(bar, self, xs, vs, act, incoming)
            if log is not None and log.due(sim.time):
                log.show(self, snap, loop["arrived_at"])
            if self.feed is not None and sim.steps % (STUCK_EVERY * CHUNK) == 0:
                stuck_feed = measure.classify(self, snap)["stuck"]
                self.feed.record(self, snap, stuck_feed)
                if not self.feed.done and (c.feed_deposit_damping or c.sleep_speed_m_s > 0.0):
                    self._damp_deposit(stuck_feed, xs, snap)  # the growing deposit damped (and sleeping)
            if sim.time < t_arrive_min or (self.feed is not None and not self.feed.done):
                continue
            # arrived: nothing left the nozzle and still flies towards the wall (particles
            # jammed in the nozzle, stuck on the wall, or flying back do not count)
            in_flight = incoming & (xs[:, 0] > 0.0)
            stuck_now = None
            if (in_flight.any() or c.deposit_local_damping > 0.0) and sim.steps % (STUCK_EVERY * CHUNK) == 0:
                stuck_now = measure.classify(self, snap)["stuck"]
                in_flight &= ~stuck_now
                self._damp_deposit(stuck_now, xs, snap)
            # not waited for: stragglers under 0.5 % of the mass, and particles flying towards
            # the wall slower than late_speed_m_s while they are at most late_max_fraction of
            # the batch (the tail of a plug the cone held back; if still in flight at the end
            # they are "late" and left out of the sprayed mass, measure.py).  A larger slow
            # mass is waited for: it is the spray.  (Between the stuck checks every 8 chunks
            # the slow set may hold parts of the deposit that move towards the wall, so it is
            # overestimated: the run waits.)
            nozzle = act & (xs[:, 0] <= 0.0)  # not what flew back past the nozzle (outside it)
            nozzle[: len(self.left_nozzle)] &= ~self.left_nozzle
            if loop["arrived_at"] is None and arrived(
                self.mass[: len(in_flight)], in_flight, vs[:, 0], c, nozzle
            ):
                loop["arrived_at"] = sim.time
            if c.stop_rule == "bracket":
                reason = self._bracket(snap, stuck_now, loop["arrived_at"])
                if reason:
                    stop_reason = reason
                    break
                continue
            resting = loop["arrived_at"] is not None and sim.time >= loop["arrived_at"] + c.settle_s
            if tracer is not None and stuck_now is not None and not resting:
                tracer.row(
                    self.trace_row(snap, stuck_now, loop["arrived_at"], t0)
                )  # the rest check traces its own
            if not resting:
                continue
            if not damped and c.rest_local_damping > 0.0:
                # the deposit settles under PFC local damping (rest_local_damping, Table 4's
                # 0.7): the bonds have no dashpot, and an undamped bonded deposit rings on the
                # wall for tenths of a second (its spread swinging by +-20 mm) before the rest
                # rule holds.  Free flight along x is not braked (no unbalanced force);
                # falling is (0.3 g), but what flies is not stuck.
                sim.set_materials(scene_contact_table(c, "rest"))
                damped = True
            # at rest (deposit_at_rest) and the stuck set is the one of the previous chunk
            if stuck_now is not None:
                stuck = stuck_now  # its damping was set above
            else:
                stuck = measure.classify(self, snap)["stuck"]
                self._damp_deposit(stuck, xs, snap)
            if tracer is not None:
                tracer.row(self.trace_row(snap, stuck, loop["arrived_at"], t0))
            key = int(stuck.sum()), float(self.mass[stuck].sum())
            if not stuck.any():  # the whole deposit left the wall (or none ever formed)
                stop_reason = "nothing stuck"
                break
            # ... and nothing new coming (a plug let go after the arrival)
            coming = not arrived(self.mass[: len(in_flight)], in_flight & ~stuck, vs[:, 0], c, nozzle)
            if deposit_at_rest(self.mass[stuck], vs[stuck], c) and key == loop["last_stuck"] and not coming:
                stop_reason = "deposit at rest"
                break
            loop["last_stuck"] = key
        if bar is not None:
            bar.close()
        if tracer is not None:
            tracer.close()
        if output is not None:
            output.finished(self)
        if frames_dir:
            self._draw(os.path.join(frames_dir, "final.png"), "end of run")
        self.timings["spray_s"] = time.perf_counter() - t0
        self.timings["total_s"] = time.perf_counter() - t_start
        out = measure.summarize(self)
        out.update(
            {
                "seed": self.seed,
                "particles": len(self.r),
                "steps": sim.steps,
                "simulated_s": sim.time,
                "dt_s": float(sim.dt[None]),
                "stop_reason": stop_reason,
                "arrived_s": loop["arrived_at"],
                "relax": self.relax_report,
                "mix": self.fractions,
                "bonds": sim.bond_counts(),
                "asleep_at_end": int(sim.asleep().sum()),
                "continuous": self.feed.summary() if self.feed is not None else None,
                "rebound_bracket_pct": [self.bracket.last["lo_pct"], self.bracket.last["hi_pct"]]
                if self.bracket is not None and self.bracket.last
                else None,
                "wall_time_s": self.timings["total_s"],
                "timings": self.timings,
            }
        )
        return out

    def _bracket(self, snap: dict, stuck: np.ndarray | None, arrived_at: float | None) -> str | None:
        """``stop_rule = bracket``: from the arrival on, every other chunk, the bracket of the
        rebound (``stop_rules.Bracket``); the reason to stop, or None."""
        if arrived_at is None or (self.sim.steps // CHUNK) % 2:
            return None
        if stuck is None:
            stuck = measure.classify(self, snap)["stuck"]
            self._damp_deposit(stuck, snap["x"])
        if self.bracket is None:
            self.bracket = Bracket(len(self.r))
        if self.bracket.check(self, snap, stuck):
            return "answers decided"
        if self.sim.time >= arrived_at + self.cfg.stop_cap_s:
            return "bracket cap"
        return None

    def _draw(self, path: str, title: str = "") -> str:
        from .frames import draw_state

        return draw_state(self, path, title)


def run_one(cfg: SprayConfig, seed: int, progress: bool = False) -> dict:
    """Build and run one spraying simulation (the unit of work of a replicate set)."""
    return SprayScene(cfg, seed).run(progress=progress)


__all__ = ["AGGREGATE", "MORTAR", "SprayScene", "run_one"]
