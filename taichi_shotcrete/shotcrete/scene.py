"""The spraying scene: mix in the pipe, relaxation, jet through the nozzle, target wall.

Order of a run (PHYSICS.md §4):

1. grading and random placement of the batch in the inlet pipe (overlaps allowed);
2. relaxation: ``relax_cycles`` cycles without gravity, velocities zeroed every
   ``relax_zero_every`` cycles, no bonds forming; the batch may expand along the pipe
   (a back plate closes the pipe's upstream end);
3. the jet: every particle gets ``speed_m_s`` along +x, gravity (-z) is switched on, and
   bonds now form on contact for the pairs of Table 6 (mortar-mortar, aggregate-mortar,
   mortar-wall) between particles that have left the nozzle outlet (``bond_in_nozzle``
   lets them bond inside too).  The nozzle is its own material ("nozzle"): the wall's linear
   contact, no bonds;
4. run until nothing moves towards the wall any more (faster than ``late_speed_m_s``, or slower
   but more than ``late_max_fraction`` of the batch, a plug moving on in the nozzle
   included: ``arrived``), then ``settle_s`` more, and until nothing is coming and the
   deposit is at rest (``deposit_at_rest``: its mass-weighted median speed below
   ``rest_speed_m_s``, its centre of mass slower than ``rest_com_speed_m_s``, and the stuck
   set unchanged over a chunk of 250 steps), or ``max_time_s``.  With ``rest_local_damping``
   > 0, from ``settle_s`` after the arrival on, mortar and aggregate carry that PFC local
   damping (0, the default, keeps ``spray_local_damping``; without any deposit damping the
   deposit rings on its undamped bonds, and Table 4's 0.7 stops the ringing); with
   ``deposit_local_damping`` > 0 (0.7 by default) the stuck particles alone carry that
   damping once stuck for ``deposit_damping_delay_s`` (2 ms) and within ``deposit_layer_m``
   (0.1 m) of the wall (updated every 8 chunks), the jet stays undamped;
5. measure (``measure.py``).
"""

from __future__ import annotations

import math
import time

import numpy as np

from .. import runtime
from ..config import paper_contact_table, paper_materials
from ..effects import Gravity
from ..simulation import Simulation
from ..walls import Cone, Plane
from . import measure
from .effect_settings import air_jet_on, apply_candidate_contacts, launch_velocities, make_air_jet
from .mix import AGGREGATE, MORTAR, grading, place_in_cylinder, solid_fractions
from .settings import SprayConfig

SIDE_M = 0.6  # domain half width across the jet [m]; particles beyond are removed (rebound)


def arrived(mass: np.ndarray, in_flight: np.ndarray, vx: np.ndarray, c: SprayConfig,
            in_nozzle: np.ndarray | None = None) -> bool:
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


class SprayScene:
    """Builds and runs one spraying simulation for a :class:`SprayConfig` and a seed."""

    def __init__(self, cfg: SprayConfig, seed: int = 0) -> None:
        self.cfg = cfg.validate()
        self.seed = int(seed)
        self.launched = False  # launch() sets it; run() then sprays without relaxing again
        rng = np.random.default_rng(self.seed)
        c = self.cfg
        r_in = c.pipe_radius_mm / 1e3
        r_out = c.outlet_radius_mm / 1e3
        self.cone_len = c.cone_length_m
        self.x_cone = -self.cone_len
        margin = 0.02
        # batch: porosity fixes the solids' volume of the nominal batch; random balls cannot
        # pack at 80 %, so they are placed over the pipe length they fill at place_solid_fraction
        self.batch_volume = math.pi * r_in**2 * c.batch_length_m
        r, phase = grading(c, self.batch_volume, rng)
        solids = float((4.0 / 3.0 * math.pi * r**3).sum())
        self.place_length = solids / (c.place_solid_fraction * math.pi * r_in**2)
        self.pipe_len = self.place_length + 2 * margin
        self.x_pipe = self.x_cone - self.pipe_len
        x0 = self.x_pipe + margin
        x = place_in_cylinder(r, x0, x0 + self.place_length, r_in, rng)
        self.fractions = solid_fractions(r, phase, self.batch_volume)
        order = np.argsort(phase, kind="stable")  # mortar first, then aggregate
        self.r, self.phase, x = r[order], phase[order], x[order]
        # materials and contacts (paper Tables 4 and 6)
        self.table = paper_contact_table(c.stiffness_unit, c.strength_unit, c.local_damping)
        scale_contact_table(self.table, c)
        mats = {m.name: m for m in paper_materials(c.local_damping)}
        self.table.materials[self.table.index("mortar")] = type(mats["mortar"])(
            "mortar", c.mortar_density, c.local_damping)
        self.table.materials[self.table.index("aggregate")] = type(mats["aggregate"])(
            "aggregate", c.aggregate_density, c.local_damping)
        # the nozzle is steel, lubricated by paste: the wall's linear contact, no bonds
        from ..materials import Material

        self.table.materials.append(Material("nozzle", 7800.0, 0.0))
        for other in ("mortar", "aggregate"):
            self.table.set_pair(other, "nozzle", self.table.pair(self.table.index(other), self.table.index("wall")))
        apply_candidate_contacts(self.table, c)  # rolling resistance, cushion (issue 7; off by default)
        # simulation
        D = c.spray_distance_m
        # the domain's ends and the capacity are rounded (to 0.1 m and to 64 particles) so that
        # runs of different settings and seeds share field shapes, and with them compiled kernels
        lo = (math.floor((self.x_pipe - 0.01) * 10) / 10, -SIDE_M, -SIDE_M)
        hi = (math.ceil((D + 0.05) * 10) / 10, SIDE_M, SIDE_M)
        rmin = min(c.mortar_radius_mm[0], c.aggregate_range_mm[0] / 2) / 1e3
        rmax = max(c.mortar_radius_mm[1], c.aggregate_range_mm[1] / 2) / 1e3
        self.sim = Simulation(self.table, (lo, hi), capacity=-(-len(self.r) // 64) * 64, radius_range=(rmin, rmax),
                              max_neighbors=48, max_walls=4, max_bonds=40, dt_safety=c.dt_safety)
        self.sim.add_wall(Plane((self.x_pipe, 0, 0), (1, 0, 0), "nozzle", display_size=2 * r_in))
        self.sim.add_wall(Cone((self.x_pipe, 0, 0), (1, 0, 0), r_in, r_in, self.pipe_len, "nozzle"))
        self.sim.add_wall(Cone((self.x_cone, 0, 0), (1, 0, 0), r_in, r_out, self.cone_len, "nozzle"))
        a = math.radians(c.spray_angle_deg)
        self.wall_normal = np.array([-math.sin(a), 0.0, -math.cos(a)])
        self.wall_index = self.sim.add_wall(Plane((D, 0, 0), tuple(self.wall_normal), "wall", display_size=1.0))
        self.gravity = Gravity((0, 0, 0))
        self.sim.add_force(self.gravity)
        self.air_jet = make_air_jet(c)  # always present, u0 = 0 until launch: no recompiling (issue 7)
        self.sim.add_force(self.air_jet)
        names = ("mortar", "aggregate")
        for ph, name in enumerate(names):
            sel = self.phase == ph
            self.sim.add_particles(x[sel], self.r[sel], name)
        self.mass = self.sim.state.m.to_numpy()[: len(self.r)].astype(float)
        self.left_nozzle = np.zeros(len(self.r), dtype=bool)
        self.mass_removed_before_launch = 0.0  # ever beyond the outlet (x > 0)
        self.relax_report: dict = {}
        self.timings: dict = {}

    # ------------------------------------------------------------------ phases
    def _bonds_forming(self, on: bool) -> None:
        for a, b in (("mortar", "mortar"), ("aggregate", "mortar"), ("mortar", "wall")):
            bp = self.table.bond(self.table.index(a), self.table.index(b))
            if bp is not None:
                self.table.set_bond(a, b, form_on_contact=on)
        self.sim.push_parameters()

    def relax(self) -> dict:
        """The paper's relaxation: cycles with velocities zeroed every few cycles."""
        c = self.cfg
        t0 = time.perf_counter()
        self._bonds_forming(False)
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
        escaped = (snap["active"][:n] != 0) & ((rho > c.pipe_radius_mm / 1e3) | (snap["x"][:n, 0] < self.x_pipe))
        if escaped.any():
            act = sim.state.active.to_numpy()
            act[np.flatnonzero(escaped)] = 0
            sim.state.active.from_numpy(act)
            self.mass_removed_before_launch = float(self.mass[escaped].sum())
        ov = measure.max_overlap_ratio(sim)
        self.relax_report = {"cycles": done, "max_overlap_over_rmin": ov, "bound": c.relax_max_overlap,
                             "within_bound": bool(ov <= c.relax_max_overlap), "removed": sim.removed_count,
                             "escaped_pipe": int(escaped.sum())}
        self.timings["relax_s"] = time.perf_counter() - t0
        return self.relax_report

    def launch(self) -> None:
        """Start the jet: uniform speed along the axis, gravity on, bonds forming; the
        candidate effects of issue 7 (air jet, angle-coupled exit speed and divergence) switch
        on here when set (``effect_settings.py``)."""
        n = len(self.r)
        v = launch_velocities(self.cfg, n, self.seed)  # speed_m_s along +x unless angle-coupled (issue 7)
        self.sim.state.v.from_numpy(np.vstack([v, np.zeros((self.sim.state.capacity - n, 3))]))
        self.gravity.set((0, 0, -9.8))
        air_jet_on(self.air_jet, self.cfg)
        # PFC local damping is not Galilean invariant: in flight it brakes every particle
        # whose unbalanced force fluctuates (bonded clusters), so the jet uses its own value
        self._set_local_damping(self.cfg.spray_local_damping, push=False)
        self._bonds_forming(True)
        self._update_bondable()
        self.launched = True

    def _damp_deposit(self, stuck: np.ndarray, x: np.ndarray | None = None) -> None:
        """``deposit_local_damping`` > 0: PFC local damping on the particles of the deposit
        (``measure.classify``'s stuck set: held by the wall through contacts and bonds) that
        have been stuck at every check for at least ``deposit_damping_delay_s`` and lie
        within ``deposit_layer_m`` of the wall (``x``: positions); none on the others (they
        keep their material's ``spray_local_damping``).  The layer leaves a bonded rope that
        still reaches out from the wall towards the nozzle free to fall or fold onto the
        wall (damped, it froze 0.4 m long in mid-air: group 1 at bond x 33, 2026-12-16).  The delay keeps a
        particle that merely bounces off the wall or the deposit undamped: a single contact
        lasts pi sqrt(m/k) = 0.07 ms (15 mm stone on the wall, kn 1e7 N/m) to 0.2 ms (on
        mortar, 1e6 N/m), against a default delay of 2 ms.  Updated where the stuck set is
        computed: every 8 chunks (2000 steps) from the earliest arrival on, every chunk once
        the rest rule is checked.  The stuck-since times (``_stuck_since``) are saved with a
        checkpoint (``output/checkpoint.py``), so a resumed run damps what the uninterrupted
        one damps."""
        a = self.cfg.deposit_local_damping
        if a <= 0.0:
            return
        now = float(self.sim.time)
        since = getattr(self, "_stuck_since", None)
        if since is None or len(since) != len(stuck):
            since = np.full(len(stuck), np.inf)
        since = np.where(stuck, np.minimum(since, now), np.inf)
        self._stuck_since = since
        on = stuck & (now - since >= self.cfg.deposit_damping_delay_s)
        if x is not None:
            p0 = np.array([self.cfg.spray_distance_m, 0.0, 0.0])
            on &= np.abs((x[: len(stuck)] - p0) @ self.wall_normal) < self.cfg.deposit_layer_m
        self.deposit_damped = on  # read by the trace
        full = np.full(self.sim.state.capacity, -1.0)
        full[: len(stuck)][on] = a
        self.sim.state.alpha_p.from_numpy(full.astype(runtime.np_real()))

    def _set_local_damping(self, alpha: float, push: bool = True) -> None:
        """Set the PFC local damping of mortar and aggregate (no recompilation)."""
        from ..materials import Material

        for name in ("mortar", "aggregate"):
            k = self.table.index(name)
            m = self.table.materials[k]
            self.table.materials[k] = Material(m.name, m.density, alpha)
        if push:
            self.sim.push_parameters()

    def _update_bondable(self, snap: dict | None = None) -> None:
        """Bonds form only between particles that have left the nozzle (unless
        ``bond_in_nozzle``): inside, the pumped concrete is sheared apart by the air.  With the
        candidate ``bond_zone_fraction`` f < 1 (bonds on impact, issue 7) only particles whose
        centre lies within the last f of the spray distance D before the wall, x > D (1 - f),
        may form new bonds; bonds already formed are kept wherever their particles go."""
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
        """Remember which particles have left the nozzle (called every chunk of steps)."""
        n = len(self.r)
        snap = snap if snap is not None else self.sim.state.snapshot()
        self.left_nozzle |= (snap["x"][:n, 0] > 0.0) | (snap["active"][:n] == 0)

    def run(self, progress: bool = False, frames_dir: str | None = None, frame_every_s: float = 0.02,
            output=None, trace_csv: str | None = None) -> dict:
        """Relax, launch and spray (a scene already launched, by hand or from a checkpoint,
        just sprays); returns the run's measured figures.  With ``frames_dir``,
        a side and front view is drawn every ``frame_every_s`` of simulated time.  With
        ``trace_csv``, the figures the run would report if it stopped now are written to that
        CSV at every stuck check from ``t_arrive_min`` on (``TRACE_COLUMNS``; a row is flushed
        as it is written, so a killed run leaves its trace so far)."""
        t_start = time.perf_counter()
        # output: VTU series, checkpoints and live view (output/run.py RunOutputs), or None
        resumed = output.resume(self) if output is not None else None
        if resumed is None and not self.launched:
            self.relax()
            self.launch()
        if output is not None:
            output.started(self)
        c = self.cfg
        sim = self.sim
        D = c.spray_distance_m
        travel = D - self.x_pipe
        t_arrive_min = travel / c.speed_m_s
        chunk = 250
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=round(c.max_time_s, 4), unit="s(sim)", dynamic_ncols=True, mininterval=1.0,
                       bar_format="{l_bar}{bar}| {n:.3f}/{total:.3f} s simulated [{elapsed}<{remaining}{postfix}]")
        t0 = time.perf_counter()
        arrived_at = None
        stop_reason = "max_time_s"
        next_frame = 0.0
        frames = []
        if frames_dir:
            import os

            from .frames import draw_state

            os.makedirs(frames_dir, exist_ok=True)
        last_stuck = None
        damped = False  # rest_local_damping switched on (after the arrival and settle_s)
        tracer = _Tracer(self, trace_csv) if trace_csv else None
        if resumed is not None:  # the loop state saved with the checkpoint
            arrived_at, next_frame = resumed["arrived_at"], resumed["next_frame"]
            last_stuck = tuple(resumed["last_stuck"]) if resumed.get("last_stuck") is not None else None
            frames = [None] * resumed["n_frames"]
        while sim.time < c.max_time_s:
            if output is not None:  # a chunk boundary: checkpoints are taken here
                output.chunk(self, {"arrived_at": arrived_at, "next_frame": next_frame, "n_frames": len(frames),
                                    "last_stuck": last_stuck})
            sim.step(chunk)
            snap = sim.state.snapshot()
            self._update_bondable(snap)
            if frames_dir and sim.time >= next_frame:
                frames.append(draw_state(self, os.path.join(frames_dir, f"frame_{len(frames):04d}.png")))
                next_frame += frame_every_s
            act = snap["active"] != 0
            xs, vs = snap["x"], snap["v"]
            incoming = measure.towards_wall(self, xs, vs, act)
            if bar is not None:
                near = act & (xs[:, 0] > D - 0.3) & (np.linalg.norm(vs, axis=1) < 1.0)
                bar.set_postfix({"steps": sim.steps, "on wall": int(near.sum()),
                                 "left domain": sim.removed_count, "incoming": int(incoming.sum())},
                                refresh=False)
                bar.n = round(sim.time, 4)
                bar.refresh()
            if sim.time < t_arrive_min:
                continue
            # arrived: nothing left the nozzle and still flies towards the wall (particles
            # jammed in the nozzle, stuck on the wall, or flying back do not count)
            in_flight = incoming & (xs[:, 0] > 0.0)
            stuck_now = None
            if (in_flight.any() or c.deposit_local_damping > 0.0) and sim.steps % (8 * chunk) == 0:
                stuck_now = measure.classify(self, snap)["stuck"]
                in_flight &= ~stuck_now
                self._damp_deposit(stuck_now, xs)
            # not waited for: stragglers under 0.5 % of the mass, and particles flying towards
            # the wall slower than late_speed_m_s while they are at most late_max_fraction of
            # the batch (the tail of a plug the cone held back, which at 2 m/s would take
            # 0.3-0.5 s to cross; if still in flight at the end they are "late" and left out of
            # the sprayed mass, measure.py).  A larger slow mass is waited for: it is the spray.
            # (Between the stuck checks every 8 chunks the slow set may hold parts of the
            # deposit that move towards the wall, so it is overestimated: the run waits.)
            nozzle = act & (xs[:, 0] <= 0.0)
            if arrived_at is None and arrived(self.mass[: len(in_flight)], in_flight, vs[:, 0], c, nozzle):
                arrived_at = sim.time
            resting = arrived_at is not None and sim.time >= arrived_at + c.settle_s
            if tracer is not None and stuck_now is not None and not resting:
                tracer.row(snap, stuck_now, arrived_at, t0)  # the rest check below traces its own
            if resting:
                if not damped and c.rest_local_damping > 0.0:
                    # the deposit settles under PFC local damping (rest_local_damping, Table
                    # 4's 0.7): the bonds have no dashpot, and an undamped bonded deposit rings
                    # on the wall for tenths of a second (its spread swinging by +-20 mm)
                    # before the rest rule holds.  Free flight along x is not braked (no
                    # unbalanced force); falling is (0.3 g), but what flies is not stuck.
                    self._set_local_damping(c.rest_local_damping)
                    damped = True
                # at rest (deposit_at_rest) and the stuck set is the one of the previous chunk
                if stuck_now is not None:
                    stuck = stuck_now  # its damping was set above
                else:
                    stuck = measure.classify(self, snap)["stuck"]
                    self._damp_deposit(stuck, xs)
                if tracer is not None:
                    tracer.row(snap, stuck, arrived_at, t0)
                key = int(stuck.sum()), float(self.mass[stuck].sum())
                if not stuck.any():
                    stop_reason = "deposit at rest"
                    break
                # ... and nothing new coming (a plug let go after the arrival)
                coming = not arrived(self.mass[: len(in_flight)], in_flight & ~stuck, vs[:, 0], c, nozzle)
                if deposit_at_rest(self.mass[stuck], vs[stuck], c) and key == last_stuck and not coming:
                    stop_reason = "deposit at rest"
                    break
                last_stuck = key
        if bar is not None:
            bar.close()
        if tracer is not None:
            tracer.close()
        if output is not None:
            output.finished(self)
        if frames_dir:
            frames.append(draw_state(self, os.path.join(frames_dir, "final.png"), "end of run"))
        self.timings["spray_s"] = time.perf_counter() - t0
        self.timings["total_s"] = time.perf_counter() - t_start
        out = measure.summarize(self)
        out.update({
            "seed": self.seed, "particles": len(self.r), "steps": sim.steps, "simulated_s": sim.time,
            "dt_s": float(sim.dt[None]), "stop_reason": stop_reason, "arrived_s": arrived_at,
            "relax": self.relax_report, "mix": self.fractions, "bonds": sim.bond_counts(),
            "wall_time_s": self.timings["total_s"], "timings": self.timings,
        })
        return out


TRACE_COLUMNS = ("time_s", "steps", "wall_s", "arrived", "rebound_pct", "spray_range_mm", "stuck_kg",
                 "sprayed_kg", "deposit_median_speed_m_s", "deposit_com_speed_m_s", "damped_kg")


class _Tracer:
    """The run's figures over time (``SprayScene.run(trace_csv=...)``): at a stuck check, the
    rebound rate and spray range the run would report if it stopped there (``measure``'s
    rules: what left the nozzle and is neither stuck nor still flying towards the wall is
    rebound), the deposit's mass and its speeds as the rest rule sees them, and the mass
    carrying ``deposit_local_damping``.  Before the arrival the rebound counts the jet
    still in the air, so only rows with ``arrived`` = 1 are figures of the finished spray."""

    def __init__(self, scene, path: str) -> None:
        import csv
        import os

        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        self.scene, self.f = scene, open(path, "w", newline="")
        self.w = csv.writer(self.f)
        self.w.writerow(TRACE_COLUMNS)
        self.f.flush()

    def row(self, snap: dict, stuck: np.ndarray, arrived_at, t0: float) -> None:
        sc = self.scene
        m = sc.mass
        cls = measure.outcome(sc, snap, measure.split(sc, snap, stuck))
        rng_mm, _ = measure.spray_range(sc, stuck, m, snap["x"])
        med, com = deposit_speeds(m[stuck], snap["v"][: len(m)][stuck]) if stuck.any() else (float("nan"),) * 2
        damped = getattr(sc, "deposit_damped", None)
        sim = sc.sim
        sprayed_kg = m[cls["sprayed"]].sum()
        vals = (sim.time, sim.steps, time.perf_counter() - t0, int(arrived_at is not None),
                measure._pct(m[cls["rebound"]].sum(), sprayed_kg),
                rng_mm, m[stuck].sum(), sprayed_kg, med, com, m[damped].sum() if damped is not None else 0.0)
        self.w.writerow([f"{q:.9g}" if isinstance(q, float) else q for q in map(_plain, vals)])  # 9 digits: a time step is ~1e-7 s
        self.f.flush()

    def close(self) -> None:
        self.f.close()


def _plain(q):
    return float(q) if isinstance(q, (float, np.floating)) else int(q) if isinstance(q, (np.integer,)) else q


def scale_contact_table(table, c: SprayConfig) -> None:
    """Apply the calibration scales (``bond_strength_scale``, ``friction_scale``,
    ``damping_scale``) to every pair of the contact table, in place."""
    import dataclasses

    if (c.bond_strength_scale, c.friction_scale, c.damping_scale) == (1.0, 1.0, 1.0):
        return
    names = table.names
    for a in range(len(names)):
        for b in range(a, len(names)):
            if not table.has_pair(a, b):
                continue
            lin = table.pair(a, b)
            table.set_pair(names[a], names[b], dataclasses.replace(
                lin, mu=lin.mu * c.friction_scale, beta=min(0.99, lin.beta * c.damping_scale),
                beta_s=min(0.99, lin.beta_s * c.damping_scale)))
            bp = table.bond(a, b)
            if bp is not None:
                table.set_bond(names[a], names[b], dataclasses.replace(
                    bp, ten=bp.ten * c.bond_strength_scale, coh=bp.coh * c.bond_strength_scale))


def run_one(cfg: SprayConfig, seed: int, progress: bool = False) -> dict:
    """Build and run one spraying simulation (the unit of work of a replicate set)."""
    return SprayScene(cfg, seed).run(progress=progress)


__all__ = ["AGGREGATE", "MORTAR", "SprayScene", "run_one"]
