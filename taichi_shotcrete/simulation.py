"""The :class:`Simulation`: particles, walls, a list of force terms, a step loop, writers.

One step, in order (HOOMD-style operations list):

1. rebuild the Verlet lists if any particle moved more than skin/2 since the last build,
   relative to the lists' common drift (``neighbor/grid.py``);
2. particle-particle contacts (``contact/linear.py``), owner loop, partner by atomic add;
3. particle-wall contacts (the same law, wall = piece B);
4. every force term in :attr:`Simulation.forces` (gravity, drag, ...), each adds into ``f``;
5. integration with local damping (``integrate.py``); particles leaving the domain box are
   removed and counted with their mass; ``f`` and ``t`` are cleared;
6. every ``check_every`` steps the host checks NaN/inf and the time step against the
   stiffness of the contacts present; writers fire on their simulated-time cadence.

Structure (capacities, number of walls slots, which force terms) is fixed when the simulation
is built; numbers (dt, stiffnesses, friction, damping, gravity) live in fields and can change
between runs without recompiling.
"""


import math
import time as _time
from dataclasses import dataclass
from typing import Callable

import numpy as np
import taichi as ti

from . import runtime
from .contact.linear import linear_force, rolling_torque, stiffness
from .contact.parallel_bond import BROKEN_SHEAR, BROKEN_TENSION, INTACT, bond_failure, bond_geometry, bond_stresses, bond_update
from .errors import SettingError, SimulationError
from .integrate import local_damping
from .materials import MaterialTable
from .neighbor.grid import NeighborSearch
from .state import ParticleState
from .walls import PLANE, Cone, Plane, WallSet


@dataclass
class _Writer:
    fn: Callable
    every: float
    next_time: float


@ti.data_oriented
class Simulation:
    """A DEM simulation of spheres and walls.

    Args:
        materials: materials and per-pair contact parameters.
        domain: ((x0, y0, z0), (x1, y1, z1)) box [m]; particles that leave it are removed
            and counted (``removed_count``, ``removed_mass``), never lost silently.
        capacity: most particles the simulation can hold.
        dt: time step [s]; ``None``: ``dt_safety`` times the critical estimate.
        radius_range: (R_min, R_max) [m] the neighbour grid is sized for; ``None``: from the
            particles present at the first step.  Later particles outside it are refused.
        skin: Verlet skin [m]; ``None``: R_min (lists rebuilt after 0.5 R_min of travel).
        max_neighbors: candidate-pair slots per owner particle.
        max_walls: wall slots.
        split_ratio: radius ratio above which particles go to the coarse grid level.
        check_every: steps between host-side checks.
        dt_safety: fraction of the critical time step used when ``dt`` is ``None``.
        max_bonds: parallel-bond slots per owner particle (0: bonds compiled out).
        serial: run the per-step loops in the calling thread (no thread-pool launch);
            ``None``: when the runtime has one thread or capacity <= 4000.
        rolling: compile in rolling resistance; ``None``: when a pair of the table has
            ``rolling_friction`` > 0 (then its value may change at run time; without it the
            pair loop is ~20 % faster).
    """

    def __init__(
        self,
        materials: MaterialTable,
        domain,
        capacity: int,
        dt: float | None = None,
        radius_range: tuple[float, float] | None = None,
        skin: float | None = None,
        max_neighbors: int = 24,
        max_walls: int = 8,
        split_ratio: float = 2.0,
        check_every: int = 100,
        dt_safety: float = 0.2,
        max_bonds: int = 0,
        serial: bool | None = None,
        rolling: bool | None = None,
    ) -> None:
        runtime.ensure_init()
        self.real = runtime.real()
        lo, hi = (np.asarray(d, dtype=float).reshape(3) for d in domain)
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi > lo)):
            raise SettingError("domain", (tuple(lo), tuple(hi)), "a box with hi > lo on every axis [m]")
        if dt is not None and not (dt > 0 and math.isfinite(dt)):
            raise SettingError("dt", dt, "a finite value > 0 [s]")
        if not (isinstance(check_every, int) and check_every >= 1):
            raise SettingError("check_every", check_every, "an integer >= 1 (steps)")
        if not (0 < dt_safety <= 1):
            raise SettingError("dt_safety", dt_safety, "0 < dt_safety <= 1")
        if skin is not None and not (skin > 0):
            raise SettingError("skin", skin, "a value > 0 [m]")
        if radius_range is not None:
            a, b = radius_range
            if not (0 < a <= b):
                raise SettingError("radius_range", radius_range, "0 < R_min <= R_max [m]")
        if not (isinstance(max_neighbors, int) and max_neighbors >= 1):
            raise SettingError("max_neighbors", max_neighbors, "an integer >= 1")
        if not (isinstance(max_bonds, int) and max_bonds >= 0):
            raise SettingError("max_bonds", max_bonds, "an integer >= 0 (bond slots per particle)")
        if materials.any_bond and max_bonds == 0:
            raise SettingError("max_bonds", 0, "an integer >= 1, since the material table defines bonds")
        self.max_bonds = max_bonds
        rt = runtime.current()
        self.serial = bool(serial) if serial is not None else (
            capacity <= 4000 or (rt is not None and rt.threads == 1 and rt.arch == "cpu"))
        self.materials = materials
        self.lo_host, self.hi_host = lo, hi
        self.dt_requested = dt
        self.dt_safety = dt_safety
        self.radius_range = radius_range
        self.skin_requested = skin
        self.max_neighbors = max_neighbors
        self.split_ratio = split_ratio
        self.check_every = check_every

        self.state = ParticleState(capacity, self.real)
        self.walls = WallSet(max_walls, self.real)
        M = materials.max_materials
        self.n_mat = M
        r = self.real
        self.p_kn = ti.field(r, (M, M))
        self.p_ks = ti.field(r, (M, M))
        self.p_mu = ti.field(r, (M, M))
        self.p_bn = ti.field(r, (M, M))
        self.p_bs = ti.field(r, (M, M))
        self.p_nt = ti.field(ti.i32, (M, M))
        self.p_em = ti.field(r, (M, M))
        self.p_kr = ti.field(r, (M, M))
        self.p_mur = ti.field(r, (M, M))  # rolling friction mu_r [-] (0: off)
        self.alpha = ti.field(r, M)
        self.dt = ti.field(r, ())
        self.lo = ti.Vector.field(3, r, ())
        self.hi = ti.Vector.field(3, r, ())
        self.lo[None] = lo
        self.hi[None] = hi
        self.hist_w = ti.Vector.field(3, r, (capacity, max(max_walls, 1)))
        self.tag_w = ti.field(ti.i32, (capacity, max(max_walls, 1)))
        self.wall_force = ti.Vector.field(3, r, max(max_walls, 1))
        self.wall_acc = ti.Vector.field(3, r, max(max_walls, 1))
        self.rebuild = ti.field(ti.i32, ())
        self.n_builds = ti.field(ti.i32, ())
        self.fused = True  # serial mode: many steps per launch (False: a launch per phase)
        # rolling resistance is compiled in only when a pair has it (it costs ~20 % of the
        # pair loop even when zero); its value can still change at run time
        self.rolling = bool(rolling) if rolling is not None else any(
            materials.pair(i, j).rolling_friction > 0
            for i in range(len(materials.materials)) for j in range(i, len(materials.materials))
            if materials.has_pair(i, j))
        self.removed_n = ti.field(ti.i32, ())
        self.removed_m = ti.field(r, ())
        self.bad = ti.field(ti.i32, ())
        self.ksum = ti.field(r, capacity)
        self.worst_dt = ti.field(r, ())
        self.n_contacts = ti.field(ti.i32, (2,))
        self.tag_w.fill(-1)
        # parallel-bond parameters per material pair
        for name in ("pb_kn", "pb_ks", "pb_ten", "pb_coh", "pb_tanphi", "pb_lam", "pb_mcf"):
            setattr(self, name, ti.field(r, (M, M)))
        self.pb_on = ti.field(ti.i32, (M, M))
        self.pb_form = ti.field(ti.i32, (M, M))
        # bond slots, kept by the owner particle; partner j >= 0 a particle, -(w + 1) wall w
        nb = max(max_bonds, 1)
        self.b_n = ti.field(ti.i32, capacity)
        self.b_j = ti.field(ti.i32, (capacity, nb))
        self.b_state = ti.field(ti.i32, (capacity, nb))
        self.b_fn = ti.field(r, (capacity, nb))
        self.b_fs = ti.Vector.field(3, r, (capacity, nb))
        self.b_mt = ti.field(r, (capacity, nb))
        self.b_mb = ti.Vector.field(3, r, (capacity, nb))
        self.b_need = ti.field(ti.i32, ())
        self.b_worst = ti.field(ti.i32, ())
        self.b_formed = ti.field(ti.i32, ())
        self.b_broken = ti.field(ti.i32, (4,))
        self.b_count = ti.field(ti.i32, ())

        self.nbr: NeighborSearch | None = None
        self.forces: list = []
        self.body_terms: list = []  # terms with a per-particle @ti.func force(sim, i)
        self.kernel_terms: list = []  # terms with their own kernel apply(sim)
        self.writers: list[_Writer] = []
        self.time = 0.0
        self.steps = 0
        self.prepared = False
        self.external_drift = None
        self.push_parameters()

    # ------------------------------------------------------------------ set-up
    def add_particles(self, x, r, material: str, v=None, w=None) -> np.ndarray:
        """Add spheres of one material; returns their indices."""
        mi = self.materials.index(material)
        r_arr = np.asarray(r, dtype=float)
        if self.nbr is not None and r_arr.size:
            lo_r, hi_r = self.nbr.r_min, self.nbr.r_max
            if r_arr.min() < lo_r * (1 - 1e-9) or r_arr.max() > hi_r * (1 + 1e-9):
                raise SettingError(
                    "radius_range",
                    (lo_r, hi_r),
                    f"a range covering the new radii {r_arr.min():.4g}..{r_arr.max():.4g} m; "
                    "set radius_range when building the simulation",
                )
        idx = self.state.add(x, r, mi, self.materials.materials[mi].density, v, w)
        if self.nbr is not None:
            self.rebuild[None] = 1
        return idx

    def add_wall(self, wall: Plane | Cone) -> int:
        """Add a plane or cone wall; returns its index."""
        return self.walls.add(wall, self.materials.index(wall.material))

    def add_force(self, term) -> None:
        """Append a force term.

        A term has ``bind(sim)`` and either a ``@ti.func force(sim, i)`` returning the force
        on particle i [N] (compiled into the step's single force loop), or ``apply(sim)``
        that launches its own kernel adding into ``state.f``.  Terms are structure: add them
        before the first step.
        """
        if self.prepared:
            raise SettingError("forces", type(term).__name__,
                               "force terms added before the first step (they are compiled in)")
        term.bind(self)
        self.forces.append(term)
        if hasattr(term, "force"):
            self.body_terms.append(term)
        else:
            self.kernel_terms.append(term)

    def add_writer(self, fn: Callable, every: float) -> None:
        """Call ``fn(sim)`` after the step at which simulated time passes each multiple of
        ``every`` [s] (``every = 0``: every step).  Writers must not change the state."""
        if not (every >= 0):
            raise SettingError("writer.every", every, "a value >= 0 [s]")
        self.writers.append(_Writer(fn, float(every), self.time))

    def set_dt(self, dt: float) -> None:
        """Change the time step (checked against the critical estimate)."""
        if not (dt > 0 and math.isfinite(dt)):
            raise SettingError("dt", dt, "a finite value > 0 [s]")
        self.dt_requested = dt
        if self.prepared:
            self._check_dt()
            self.dt[None] = dt

    def push_parameters(self) -> None:
        """Copy the material table into the Taichi fields (no recompilation)."""
        M = self.n_mat
        arrays = {k: np.zeros((M, M)) for k in ("kn", "ks", "mu", "beta", "beta_s", "emod", "kratio",
                                                 "rolling_friction")}
        nt = np.zeros((M, M), dtype=np.int32)
        arrays["kratio"][:] = 1.0
        for i in range(len(self.materials.materials)):
            for j in range(len(self.materials.materials)):
                if self.materials.has_pair(i, j):
                    p = self.materials.pair(i, j)
                    for k in arrays:
                        arrays[k][i, j] = getattr(p, k)
                    nt[i, j] = int(p.dp_no_tension)
        f = runtime.np_real()
        self.p_kn.from_numpy(arrays["kn"].astype(f))
        self.p_ks.from_numpy(arrays["ks"].astype(f))
        self.p_mu.from_numpy(arrays["mu"].astype(f))
        self.p_bn.from_numpy(arrays["beta"].astype(f))
        self.p_bs.from_numpy(arrays["beta_s"].astype(f))
        self.p_em.from_numpy(arrays["emod"].astype(f))
        self.p_kr.from_numpy(arrays["kratio"].astype(f))
        if arrays["rolling_friction"].max() > 0 and not getattr(self, "rolling", True):
            raise SettingError("rolling_friction", float(arrays["rolling_friction"].max()),
                               "0 here: this simulation was built without rolling resistance (it is compiled in only "
                               "when a pair has rolling_friction > 0 before the Simulation is built)")
        self.p_mur.from_numpy(arrays["rolling_friction"].astype(f))
        self.p_nt.from_numpy(nt)
        al = np.zeros(M, dtype=f)
        for i, m in enumerate(self.materials.materials):
            al[i] = m.local_damping
        self.alpha.from_numpy(al)
        pb = {k: np.zeros((M, M), dtype=f) for k in ("kn", "ks", "ten", "coh", "tanphi", "lam", "mcf")}
        on = np.zeros((M, M), dtype=np.int32)
        form = np.zeros((M, M), dtype=np.int32)
        nm = len(self.materials.materials)
        for i in range(nm):
            for j in range(nm):
                b = self.materials.bond(i, j)
                if b is None:
                    continue
                on[i, j] = 1
                form[i, j] = int(b.form_on_contact)
                for k in ("kn", "ks", "ten", "coh", "lam", "mcf"):
                    pb[k][i, j] = getattr(b, k)
                pb["tanphi"][i, j] = math.tan(math.radians(b.fa_deg))
        for k, arr in pb.items():
            getattr(self, f"pb_{k}").from_numpy(arr)
        self.pb_on.from_numpy(on)
        self.pb_form.from_numpy(form)

    def _validate_pairs(self) -> None:
        snap_mat = self.state.mat.to_numpy()[: self.state.count]
        snap_act = self.state.active.to_numpy()[: self.state.count]
        pmats = sorted(set(snap_mat[snap_act != 0].tolist()))
        wmats = sorted({int(self.walls.mat[k]) for k in range(len(self.walls.walls))})
        names = self.materials.names
        for a in pmats:
            for b in pmats + wmats:
                if not self.materials.has_pair(a, b):
                    raise SettingError(
                        f"contacts.{names[min(a, b)]}_{names[max(a, b)]}",
                        None,
                        "contact parameters for every material pair that can touch",
                    )

    def critical_dt(self) -> tuple[float, int]:
        """PFC-style critical time step estimate and the particle that sets it.

        dt_crit = min_i f_i min( sqrt(m_i / kn_i), sqrt(I_i / (ks_i R_i^2)) ), with kn_i, ks_i
        the stiffest pair the particle's material has, and f = sqrt(1 + beta^2) - beta the
        dashpot correction (PFC divides the stiffness by f^2).
        """
        n = self.state.count
        if n == 0:
            return math.inf, -1
        m = self.state.m.to_numpy()[:n]
        rr = self.state.r.to_numpy()[:n]
        inertia = self.state.inertia.to_numpy()[:n]
        mat = self.state.mat.to_numpy()[:n]
        act = self.state.active.to_numpy()[:n]
        best, who = math.inf, -1
        nm = len(self.materials.materials)
        for a in sorted(set(mat[act != 0].tolist())):
            sel = np.flatnonzero((mat == a) & (act != 0))
            kn = np.zeros(len(sel))
            ks = np.zeros(len(sel))
            beta = 0.0
            for b in range(nm):
                if not self.materials.has_pair(a, b):
                    continue
                p = self.materials.pair(a, b)
                if p.emod > 0:
                    kn_b = math.pi * rr[sel] * p.emod  # ball-wall form, the stiffest
                    ks_b = kn_b / p.kratio
                else:
                    kn_b = np.full(len(sel), p.kn)
                    ks_b = np.full(len(sel), p.ks)
                bond = self.materials.bond(a, b)
                if bond is not None:
                    area = math.pi * (bond.lam * rr[sel]) ** 2
                    kn_b = kn_b + bond.kn * area
                    ks_b = ks_b + bond.ks * area
                    # rotation against bending: I / (k̄n Ī) expressed as an equivalent ks R^2
                    ib = 0.25 * math.pi * (bond.lam * rr[sel]) ** 4
                    ks_b = np.maximum(ks_b, bond.kn * ib / rr[sel] ** 2)
                kn = np.maximum(kn, kn_b)
                ks = np.maximum(ks, ks_b)
                beta = max(beta, p.beta, p.beta_s)
            f = math.sqrt(1 + beta * beta) - beta
            with np.errstate(divide="ignore"):
                dtt = np.where(kn > 0, np.sqrt(m[sel] / np.where(kn > 0, kn, 1)), np.inf)
                dtr = np.where(ks > 0, np.sqrt(inertia[sel] / np.where(ks > 0, ks * rr[sel] ** 2, 1)), np.inf)
            d = f * np.minimum(dtt, dtr)
            k = int(np.argmin(d))
            if d[k] < best:
                best, who = float(d[k]), int(sel[k])
        return best, who

    def _check_dt(self) -> None:
        crit, who = self.critical_dt()
        if self.dt_requested is None:
            if not math.isfinite(crit):
                raise SettingError("dt", None, "a value [s]: no stiffness is set to estimate it from")
            return
        if self.dt_requested > crit:
            mat = self.materials.names[int(self.state.mat[who])]
            raise SettingError(
                "dt",
                self.dt_requested,
                f"<= {crit:.4g} s, the critical time step estimate",
                f"set by particle {who} ({mat}, R = {float(self.state.r[who]):.4g} m)",
            )

    def prepare(self) -> None:
        """Validate and build everything needed to step (called by the first step)."""
        if self.prepared:
            return
        n = self.state.count
        if n == 0:
            raise SettingError("particles", 0, "at least one particle before stepping")
        self._validate_pairs()
        self.push_parameters()
        self._check_dt()
        crit, _ = self.critical_dt()
        self.dt[None] = self.dt_requested if self.dt_requested is not None else self.dt_safety * crit
        rr = self.state.r.to_numpy()[:n]
        r_min, r_max = self.radius_range if self.radius_range is not None else (rr.min(), rr.max())
        if rr.min() < r_min * (1 - 1e-9) or rr.max() > r_max * (1 + 1e-9):
            raise SettingError("radius_range", (r_min, r_max), f"a range covering {rr.min():.4g}..{rr.max():.4g} m")
        skin = self.skin_requested if self.skin_requested is not None else r_min
        self.nbr = NeighborSearch(
            self.state, self.lo_host, self.hi_host, r_min, r_max, skin,
            self.max_neighbors, self.split_ratio, self.real, serial=self.serial,
        )
        if self.external_drift is not None:  # the caller sets the lists' drift (slabs.py)
            self.nbr.drift_auto[None] = 0
            self.nbr.drift[None] = self.external_drift
        self.prepared = True
        self._remove_outside()
        self._build()

    # ------------------------------------------------------------------ stepping
    @property
    def dt_value(self) -> float:
        return float(self.dt[None]) if self.prepared else (self.dt_requested or float("nan"))

    def _build(self) -> None:
        need, worst = self.nbr.build()
        if need > self.nbr.K:
            raise SimulationError(
                f"step {self.steps}: particle {worst} has {need} neighbour candidates but "
                f"setting 'max_neighbors' = {self.nbr.K}; raise it to at least {need}"
            )
        self.rebuild[None] = 0

    def step(self, n: int = 1) -> None:
        """Advance ``n`` steps."""
        if not self.prepared:
            self.prepare()
        if self.serial and self.fused and not self.kernel_terms:
            self._step_fused(n)
            return
        dt = float(self.dt[None])
        for _ in range(n):
            if self.rebuild[None] != 0:
                self._build()
            self._forces()
            for term in self.kernel_terms:
                term.apply(self)
            self._integrate()
            self.steps += 1
            self.time += dt
            self._after_step()

    @staticmethod
    def _writer_due(wr: _Writer, t: float) -> bool:
        return t >= wr.next_time - 1e-12 * max(1.0, t)

    def _after_step(self) -> None:
        """Host checks every ``check_every`` steps, then the writers that are due."""
        if self.steps % self.check_every == 0:
            self.check()
            if self.max_bonds > 0:
                self._check_bond_capacity()
        for wr in self.writers:
            if self._writer_due(wr, self.time):
                wr.fn(self)
                wr.next_time = self.time + wr.every if wr.every > 0 else self.time

    def _step_fused(self, n: int) -> None:
        """Serial mode: many steps per kernel launch, the same arithmetic in the same order
        as the one-launch-per-phase loop (bitwise equal results), stopping at every host
        check and writer time."""
        dt = float(self.dt[None])
        left = n
        while left > 0:
            k = min(left, self.check_every - self.steps % self.check_every)
            t = self.time
            for wr in self.writers:  # stop at the step after which the next writer is due
                tt, q = t, 0
                while q < k:
                    tt += dt
                    q += 1
                    if self._writer_due(wr, tt):
                        break
                k = min(k, q)
            done = int(self._steps_serial(k))
            self.nbr.builds += int(self.n_builds[None])
            for _ in range(done):
                self.steps += 1
                self.time += dt
            left -= done
            if done < k:  # a rebuild found more candidates than slots
                self._build()  # raises with the particle and the size needed
            self._after_step()

    @ti.kernel
    def _steps_serial(self, n: ti.i32) -> ti.i32:
        """``n`` whole steps in one launch, all loops in the calling thread: neighbour
        rebuild when due, forces, integration.  Returns the steps done (fewer when a
        rebuild needs more neighbour slots than there are)."""
        done = 0
        self.n_builds[None] = 0
        if self.state.n_used[None] >= 0:  # below the top level: serial
            for _s in range(n):
                if self.serial_step() == 0:
                    break
                done += 1
        return done

    @ti.func
    def serial_step(self) -> ti.i32:
        """One whole step (rebuild when due, forces, integration) for a caller below a
        kernel's top level, so that every loop runs in the calling thread.  Returns 0
        without stepping when a rebuild needs more neighbour slots than there are."""
        ok = 1
        if self.rebuild[None] != 0:
            self.nbr.build_body()
            self.n_builds[None] += 1
            if self.nbr.max_needed[None] > self.nbr.K:
                ok = 0
            else:
                self.rebuild[None] = 0
        if ok == 1:
            for i in range(self.state.n_used[None]):
                self._force_one(i)
            m = ti.max(self.state.n_used[None], self.walls.count[None])
            for i in range(m):
                self._integrate_one(i)
            self.nbr.tau[None] += self.dt[None]
        return ok

    def run(self, steps: int | None = None, until: float | None = None, progress: bool = False,
            status: Callable | None = None, chunk: int = 200) -> None:
        """Run ``steps`` steps, or until simulated time ``until`` [s].

        Args:
            progress: show a progress bar (steps, simulated time, time left).
            status: ``status(sim) -> dict`` of extra figures shown in the bar.
            chunk: steps between progress updates.
        """
        if not self.prepared:
            self.prepare()
        if steps is None:
            if until is None:
                raise SettingError("run", None, "steps or until")
            steps = max(0, int(math.ceil((until - self.time) / float(self.dt[None]) - 1e-9)))
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=steps, unit="step", dynamic_ncols=True, mininterval=1.0)
        done = 0
        while done < steps:
            k = min(chunk, steps - done)
            self.step(k)
            done += k
            if bar is not None:
                post = {"t": f"{self.time:.4g}s"}
                if status is not None:
                    post.update(status(self))
                bar.set_postfix(post, refresh=False)
                bar.update(k)
        if bar is not None:
            bar.close()

    @ti.kernel
    def _forces(self):
        """All forces of one step in one loop over particles: owned contacts (partner by
        atomic add), walls, bonds, and every body-force term's ``force(sim, i)``."""
        if ti.static(self.serial):
            # a loop below the kernel's top level runs in the calling thread: no thread-pool
            # wake-up (~0.14 ms a launch on these machines), the faster choice for small sets
            if self.state.n_used[None] >= 0:
                for i in range(self.state.n_used[None]):
                    self._force_one(i)
        else:
            for i in range(self.state.n_used[None]):
                self._force_one(i)

    @ti.func
    def _force_one(self, i):
        if self.state.active[i] != 0:
            fi, mi = self._pair_forces_of(i)
            if ti.static(self.walls.capacity > 0):
                fw, mw = self._wall_forces_of(i)
                fi += fw
                mi += mw
            if ti.static(self.max_bonds > 0):
                fb, mb = self._bond_forces_of(i)
                fi += fb
                mi += mb
            for term in ti.static(self.body_terms):
                fi += term.force(self, i)
            self.state.f[i] += fi
            self.state.t[i] += mi

    @ti.func
    def _pair_forces_of(self, i):
        dt = self.dt[None]
        fi = ti.Vector([0.0, 0.0, 0.0])
        ti_ = ti.Vector([0.0, 0.0, 0.0])
        xi = self.state.x[i]
        ri = self.state.r[i]
        mi = self.state.m[i]
        ai = self.state.mat[i]
        for k in range(self.nbr.nbr_n[i]):
            j = self.nbr.nbr[i, k]
            dx = self.state.x[j] - xi
            rsum = ri + self.state.r[j]
            d2 = dx.norm_sqr()
            if self.state.active[j] != 0 and d2 < rsum * rsum and d2 > 0.0:
                d = ti.sqrt(d2)
                gap = d - rsum
                n = dx / d
                arm_i = (ri + 0.5 * gap) * n
                arm_j = arm_i - dx
                vrel = (self.state.v[j] + self.state.w[j].cross(arm_j)) - (self.state.v[i] + self.state.w[i].cross(arm_i))
                mj = self.state.m[j]
                aj = self.state.mat[j]
                kn, ks = stiffness(self.p_kn[ai, aj], self.p_ks[ai, aj], self.p_em[ai, aj],
                                   self.p_kr[ai, aj], ri, self.state.r[j], False)
                F, fs, fn = linear_force(gap, n, vrel, self.nbr.hist[i, k], kn, ks,
                                         self.p_mu[ai, aj], self.p_bn[ai, aj], self.p_bs[ai, aj],
                                         self.p_nt[ai, aj], mi * mj / (mi + mj), dt)
                self.nbr.hist[i, k] = fs
                if ti.static(self.max_bonds > 0):
                    if self.pb_form[ai, aj] != 0:
                        self._form_bond(i, j)
                fi += F
                self.state.f[j] -= F
                ft = F - F.dot(n) * n
                if ft.norm_sqr() > 0.0:  # a purely normal force has no moment about centres
                    ti_ += arm_i.cross(F)
                    self.state.t[j] -= arm_j.cross(F)
                mur = self.p_mur[ai, aj]
                if ti.static(self.rolling) and mur > 0.0:
                    rj = self.state.r[j]
                    mr = rolling_torque(n, self.state.w[i] - self.state.w[j], mur, ri * rj / (ri + rj),
                                        kn * (-gap), 1.0 / self.state.inertia[i] + 1.0 / self.state.inertia[j], dt)
                    ti_ += mr
                    self.state.t[j] -= mr
            elif self.nbr.hist[i, k].norm_sqr() > 0.0:
                # contact lost: forget its shear history (written only when there is one)
                self.nbr.hist[i, k] = ti.Vector([0.0, 0.0, 0.0])
        return fi, ti_

    @ti.func
    def _wall_forces_of(self, i):
        dt = self.dt[None]
        fi = ti.Vector([0.0, 0.0, 0.0])
        ti_ = ti.Vector([0.0, 0.0, 0.0])
        for w in range(self.walls.count[None]):
            # quick reject for planes before the general surface query
            if self.walls.kind[w] == PLANE and self.walls.plane_distance(w, self.state.x[i]) >= self.state.r[i]:
                if self.hist_w[i, w].norm_sqr() > 0.0:
                    self.hist_w[i, w] = ti.Vector([0.0, 0.0, 0.0])
                continue
            sd, n, q = self.walls.surface(w, self.state.x[i])
            gap = sd - self.state.r[i]
            if gap < 0.0:
                ai = self.state.mat[i]
                aw = self.walls.mat[w]
                arm = (self.state.r[i] + 0.5 * gap) * n
                vrel = self.walls.vel[w] - (self.state.v[i] + self.state.w[i].cross(arm))
                kn, ks = stiffness(self.p_kn[ai, aw], self.p_ks[ai, aw], self.p_em[ai, aw],
                                   self.p_kr[ai, aw], self.state.r[i], self.state.r[i], True)
                F, fs, fn = linear_force(gap, n, vrel, self.hist_w[i, w], kn, ks,
                                         self.p_mu[ai, aw], self.p_bn[ai, aw], self.p_bs[ai, aw],
                                         self.p_nt[ai, aw], self.state.m[i], dt)
                self.hist_w[i, w] = fs
                if ti.static(self.max_bonds > 0):
                    if self.pb_form[ai, aw] != 0:
                        self._form_bond(i, -(w + 1))
                fi += F
                ti_ += arm.cross(F)
                self.wall_acc[w] -= F
                mur = self.p_mur[ai, aw]
                if ti.static(self.rolling) and mur > 0.0:
                    ti_ += rolling_torque(n, self.state.w[i], mur, self.state.r[i], kn * (-gap),
                                          1.0 / self.state.inertia[i], dt)
            elif self.hist_w[i, w].norm_sqr() > 0.0:
                self.hist_w[i, w] = ti.Vector([0.0, 0.0, 0.0])
        return fi, ti_

    @ti.func
    def _form_bond(self, i, j):
        """Give owner i a bond with partner j (particle, or -(w+1) for wall w) unless it has
        one (intact, or broken and still touching) or either is not ``bondable``.  Forces
        start at zero."""
        found = self.state.bondable[i] == 0 or (j >= 0 and self.state.bondable[j] == 0)
        for s in range(self.b_n[i]):
            if self.b_j[i, s] == j:
                found = True
        if not found:
            s = self.b_n[i]
            if s < self.max_bonds:
                self.b_j[i, s] = j
                self.b_state[i, s] = INTACT
                self.b_fn[i, s] = 0.0
                self.b_fs[i, s] = ti.Vector([0.0, 0.0, 0.0])
                self.b_mt[i, s] = 0.0
                self.b_mb[i, s] = ti.Vector([0.0, 0.0, 0.0])
                self.b_n[i] = s + 1
                self.b_formed[None] += 1
            else:
                if s + 1 > self.b_need[None]:
                    self.b_worst[None] = i
                ti.atomic_max(self.b_need[None], s + 1)

    @ti.func
    def _bond_forces_of(self, i):
        """Forces and moments of owner i's bonds (partner's share by atomic add)."""
        dt = self.dt[None]
        fi = ti.Vector([0.0, 0.0, 0.0])
        mi = ti.Vector([0.0, 0.0, 0.0])
        xi = self.state.x[i]
        ri = self.state.r[i]
        ai = self.state.mat[i]
        s = 0
        while s < self.b_n[i]:
            j = self.b_j[i, s]
            n = ti.Vector([0.0, 0.0, 1.0])
            gap = 0.0
            arm_i = ti.Vector([0.0, 0.0, 0.0])
            arm_j = ti.Vector([0.0, 0.0, 0.0])
            vrel = ti.Vector([0.0, 0.0, 0.0])
            wrel = -self.state.w[i]
            rmin = ri
            aj = 0
            alive = True
            if j >= 0:
                alive = self.state.active[j] != 0
                dx = self.state.x[j] - xi
                d = dx.norm()
                if d > 0.0:
                    n = dx / d
                gap = d - ri - self.state.r[j]
                arm_i = (ri + 0.5 * gap) * n
                arm_j = arm_i - dx
                vrel = (self.state.v[j] + self.state.w[j].cross(arm_j)) - (self.state.v[i] + self.state.w[i].cross(arm_i))
                wrel = self.state.w[j] - self.state.w[i]
                rmin = ti.min(ri, self.state.r[j])
                aj = self.state.mat[j]
            else:
                w = -j - 1
                sd, nw, q = self.walls.surface(w, xi)
                n = nw
                gap = sd - ri
                arm_i = (ri + 0.5 * gap) * n
                vrel = self.walls.vel[w] - (self.state.v[i] + self.state.w[i].cross(arm_i))
                aj = self.walls.mat[w]
            remove = not alive
            if alive and self.b_state[i, s] == INTACT:
                rbar = self.pb_lam[ai, aj] * rmin
                area, inertia, polar = bond_geometry(rbar)
                fn, fs, mt, mb = bond_update(n, vrel, wrel, dt, self.b_fn[i, s], self.b_fs[i, s],
                                             self.b_mt[i, s], self.b_mb[i, s], self.pb_kn[ai, aj],
                                             self.pb_ks[ai, aj], area, inertia, polar)
                sigma, tau = bond_stresses(fn, fs, mt, mb, rbar, area, inertia, polar, self.pb_mcf[ai, aj])
                mode = bond_failure(sigma, tau, fn, area, self.pb_ten[ai, aj], self.pb_coh[ai, aj],
                                    self.pb_tanphi[ai, aj])
                if mode != 0:
                    self.b_state[i, s] = mode
                    self.b_broken[mode] += 1
                    fn = 0.0
                    fs = ti.Vector([0.0, 0.0, 0.0])
                    mt = 0.0
                    mb = ti.Vector([0.0, 0.0, 0.0])
                self.b_fn[i, s] = fn
                self.b_fs[i, s] = fs
                self.b_mt[i, s] = mt
                self.b_mb[i, s] = mb
                fB = fn * n + fs  # on the partner
                mB = mt * n + mb
                fi -= fB
                mi += -mB - arm_i.cross(fB)
                if j >= 0:
                    self.state.f[j] += fB
                    self.state.t[j] += mB + arm_j.cross(fB)
                else:
                    self.wall_acc[-j - 1] += fB
            elif alive and gap > 0.0:
                remove = True  # a broken bond is forgotten once its pieces separate
            if remove:
                last = self.b_n[i] - 1
                self.b_j[i, s] = self.b_j[i, last]
                self.b_state[i, s] = self.b_state[i, last]
                self.b_fn[i, s] = self.b_fn[i, last]
                self.b_fs[i, s] = self.b_fs[i, last]
                self.b_mt[i, s] = self.b_mt[i, last]
                self.b_mb[i, s] = self.b_mb[i, last]
                self.b_n[i] = last
            else:
                s += 1
        return fi, mi

    @ti.kernel
    def _install(self, gmin: ti.f64, gmax: ti.f64):
        for i in range(self.state.n_used[None]):
            if self.state.active[i] != 0:
                ai = self.state.mat[i]
                for k in range(self.nbr.nbr_n[i]):
                    j = self.nbr.nbr[i, k]
                    if self.state.active[j] != 0 and self.pb_on[ai, self.state.mat[j]] != 0:
                        gap = (self.state.x[j] - self.state.x[i]).norm() - self.state.r[i] - self.state.r[j]
                        if gmin <= gap and gap <= gmax:
                            self._form_bond(i, j)
                for w in range(self.walls.count[None]):
                    if self.pb_on[ai, self.walls.mat[w]] != 0:
                        sd, n, q = self.walls.surface(w, self.state.x[i])
                        gap = sd - self.state.r[i]
                        if gmin <= gap and gap <= gmax:
                            self._form_bond(i, -(w + 1))

    def install_bonds(self, gap_min: float = -math.inf, gap_max: float = 0.0) -> int:
        """Bond every pair (and particle-wall contact) whose materials have bond parameters
        and whose gap lies in [gap_min, gap_max] [m] now (PFC ``bond gap``).  Returns the
        number of bonds formed."""
        if self.max_bonds == 0:
            raise SettingError("max_bonds", 0, "an integer >= 1 to install bonds")
        if not (gap_min <= gap_max):
            raise SettingError("bond gap", (gap_min, gap_max), "gap_min <= gap_max [m]")
        if not self.prepared:
            self.prepare()
        if gap_max > self.nbr.skin_host:
            raise SettingError("bond gap", gap_max, f"<= the Verlet skin {self.nbr.skin_host:.4g} m")
        before = int(self.b_formed[None])
        self._install(max(gap_min, -1e30), gap_max)
        self._check_bond_capacity()
        return int(self.b_formed[None]) - before

    def _check_bond_capacity(self) -> None:
        need = int(self.b_need[None])
        if need > self.max_bonds:
            raise SimulationError(
                f"step {self.steps}: particle {int(self.b_worst[None])} needs {need} bond slots but "
                f"setting 'max_bonds' = {self.max_bonds}; raise it to at least {need}"
            )

    @ti.kernel
    def _count_bonds(self) -> ti.i32:
        self.b_count[None] = 0
        for i in range(self.state.n_used[None]):
            for s in range(self.b_n[i]):
                if self.b_state[i, s] == INTACT:
                    self.b_count[None] += 1
        return self.b_count[None]

    def bond_counts(self) -> dict[str, int]:
        """Bonds formed so far, intact now, and broken in tension / shear so far."""
        intact = self._count_bonds() if self.max_bonds > 0 else 0
        return {
            "formed": int(self.b_formed[None]),
            "intact": int(intact),
            "broken_tension": int(self.b_broken[BROKEN_TENSION]),
            "broken_shear": int(self.b_broken[BROKEN_SHEAR]),
        }

    def bonds(self) -> dict[str, np.ndarray]:
        """Every bond slot in use: owner, partner (-(w+1) for wall w), state, F̄n [N], F̄s [N],
        M̄t [N m], M̄b [N m] (force and moments on the partner)."""
        n = self.state.count
        cnt = self.b_n.to_numpy()[:n]
        own = np.repeat(np.arange(n), cnt)
        slot = np.concatenate([np.arange(c) for c in cnt]) if n else np.zeros(0, int)
        out = {"owner": own, "partner": self.b_j.to_numpy()[own, slot],
               "state": self.b_state.to_numpy()[own, slot]}
        out["fn"] = self.b_fn.to_numpy()[own, slot]
        out["fs"] = self.b_fs.to_numpy()[own, slot]
        out["mt"] = self.b_mt.to_numpy()[own, slot]
        out["mb"] = self.b_mb.to_numpy()[own, slot]
        return out

    def fix(self, indices, fixed: bool = True) -> None:
        """Prescribe the velocity of particles: fixed ones move with their current v and w,
        ignoring forces (for loading tests)."""
        arr = self.state.fixed.to_numpy()
        arr[np.asarray(indices, dtype=np.int64)] = int(fixed)
        self.state.fixed.from_numpy(arr)

    @ti.kernel
    def _integrate(self):
        nw = self.walls.count[None]
        n = ti.max(self.state.n_used[None], nw)
        if ti.static(self.serial):
            if n >= 0:
                for i in range(n):
                    self._integrate_one(i)
        else:
            for i in range(n):
                self._integrate_one(i)
        self.nbr.tau[None] += self.dt[None]  # after the loop: one clock for every particle

    @ti.func
    def _integrate_one(self, i):
        dt = self.dt[None]
        lo = self.lo[None]
        hi = self.hi[None]
        half = 0.5 * self.nbr.skin[None]
        nw = self.walls.count[None]
        if i < nw:
            # forces of this step are complete: publish them, move walls
            self.wall_force[i] = self.wall_acc[i]
            self.wall_acc[i] = ti.Vector([0.0, 0.0, 0.0])
            self.walls.translate(i, dt)
        if i < self.state.n_used[None] and self.state.active[i] != 0:
            if self.state.fixed[i] == 0:
                alpha = self.alpha[self.state.mat[i]]
                if self.state.alpha_p[i] >= 0.0:  # a per-particle value (the scene's deposit damping)
                    alpha = self.state.alpha_p[i]
                F = local_damping(self.state.f[i], self.state.v[i], alpha)
                T = local_damping(self.state.t[i], self.state.w[i], alpha)
                self.state.v[i] += F / self.state.m[i] * dt
                self.state.w[i] += T / self.state.inertia[i] * dt
            self.state.x[i] += self.state.v[i] * dt
            p = self.state.x[i]
            if (p < lo).any() or (p > hi).any():
                self.state.active[i] = 0
                self.removed_n[None] += 1
                self.removed_m[None] += self.state.m[i]
            else:
                # travel relative to the common drift since the build (neighbor/grid.py);
                # tau counts the time since the build up to the start of this step
                ref = self.nbr.x_build[i] + self.nbr.drift[None] * (self.nbr.tau[None] + dt)
                if (p - ref).norm_sqr() > half * half:
                    self.rebuild[None] = 1
        if i < self.state.n_used[None]:
            self.state.f[i] = ti.Vector([0.0, 0.0, 0.0])
            self.state.t[i] = ti.Vector([0.0, 0.0, 0.0])

    @ti.kernel
    def _remove_outside(self):
        lo = self.lo[None]
        hi = self.hi[None]
        for i in range(self.state.n_used[None]):
            if self.state.active[i] != 0:
                p = self.state.x[i]
                if (p < lo).any() or (p > hi).any():
                    self.state.active[i] = 0
                    self.removed_n[None] += 1
                    self.removed_m[None] += self.state.m[i]

    # ------------------------------------------------------------------ checks
    @ti.kernel
    def _scan_state(self) -> ti.i32:
        """Index of the first particle with a non-finite x, v or w (-1 if none); fills ksum."""
        self.bad[None] = 2147483647
        self.n_contacts[0] = 0
        self.n_contacts[1] = 0
        for i in range(self.state.n_used[None]):
            self.ksum[i] = 0.0
        for i in range(self.state.n_used[None]):
            if self.state.active[i] != 0:
                ok = True
                for c in ti.static(range(3)):
                    for a in ti.static([self.state.x[i][c], self.state.v[i][c], self.state.w[i][c]]):
                        if ti.math.isnan(a) or ti.math.isinf(a):
                            ok = False
                if not ok:
                    ti.atomic_min(self.bad[None], i)
        for i in range(self.state.n_used[None]):
            if self.state.active[i] != 0:
                for k in range(self.nbr.nbr_n[i]):
                    j = self.nbr.nbr[i, k]
                    gap = (self.state.x[j] - self.state.x[i]).norm() - self.state.r[i] - self.state.r[j]
                    if self.state.active[j] != 0 and gap < 0.0:
                        kn, ks = stiffness(self.p_kn[self.state.mat[i], self.state.mat[j]], self.p_ks[self.state.mat[i], self.state.mat[j]],
                                           self.p_em[self.state.mat[i], self.state.mat[j]], self.p_kr[self.state.mat[i], self.state.mat[j]],
                                           self.state.r[i], self.state.r[j], False)
                        self.ksum[i] += kn
                        self.ksum[j] += kn
                        self.n_contacts[0] += 1
                for w in range(self.walls.count[None]):
                    sd, n, q = self.walls.surface(w, self.state.x[i])
                    if sd - self.state.r[i] < 0.0:
                        kn, ks = stiffness(self.p_kn[self.state.mat[i], self.walls.mat[w]], self.p_ks[self.state.mat[i], self.walls.mat[w]],
                                           self.p_em[self.state.mat[i], self.walls.mat[w]], self.p_kr[self.state.mat[i], self.walls.mat[w]],
                                           self.state.r[i], self.state.r[i], True)
                        self.ksum[i] += kn
                        self.n_contacts[1] += 1
                if ti.static(self.max_bonds > 0):
                    for b in range(self.b_n[i]):
                        j = self.b_j[i, b]
                        if self.b_state[i, b] == INTACT:
                            aj = 0
                            rmin = self.state.r[i]
                            if j >= 0:
                                aj = self.state.mat[j]
                                rmin = ti.min(rmin, self.state.r[j])
                            else:
                                aj = self.walls.mat[-j - 1]
                            rbar = self.pb_lam[self.state.mat[i], aj] * rmin
                            kb = self.pb_kn[self.state.mat[i], aj] * 3.141592653589793 * rbar * rbar
                            self.ksum[i] += kb
                            if j >= 0:
                                self.ksum[j] += kb
        out = -1
        if self.bad[None] != 2147483647:
            out = self.bad[None]
        return out

    def check(self) -> None:
        """Host-side checks: NaN/inf and dt against the contacts' total stiffness.

        The stability limit of the central-difference scheme for a particle against the
        contacts it has is dt < 2 sqrt(m / sum kn); above it the run raises.
        """
        bad = self._scan_state()
        if bad >= 0:
            raise SimulationError(
                f"step {self.steps} (t = {self.time:.6g} s): particle {bad} has a non-finite "
                f"position or velocity (x = {tuple(self.state.x[bad])}); lower setting 'dt' "
                f"(now {float(self.dt[None]):.4g} s) or check the contact parameters"
            )
        n = self.state.count
        ks = self.ksum.to_numpy()[:n]
        if ks.max(initial=0.0) > 0:
            m = self.state.m.to_numpy()[:n]
            with np.errstate(divide="ignore"):
                lim = np.where(ks > 0, 2.0 * np.sqrt(m / np.where(ks > 0, ks, 1.0)), np.inf)
            i = int(np.argmin(lim))
            if float(self.dt[None]) > lim[i]:
                raise SimulationError(
                    f"step {self.steps} (t = {self.time:.6g} s): setting 'dt' = {float(self.dt[None]):.4g} s "
                    f"exceeds the stability limit {lim[i]:.4g} s of particle {i} against its "
                    f"contacts (total stiffness {ks[i]:.4g} N/m); lower 'dt'"
                )

    # ------------------------------------------------------------------ queries
    @property
    def removed_count(self) -> int:
        return int(self.removed_n[None])

    @property
    def removed_mass(self) -> float:
        return float(self.removed_m[None])

    def contacts(self) -> tuple[int, int]:
        """(particle-particle overlaps, particle-wall overlaps) at present."""
        if not self.prepared:
            self.prepare()
        self._scan_state()
        return int(self.n_contacts[0]), int(self.n_contacts[1])

    def snapshot(self) -> dict[str, np.ndarray]:
        """Particle arrays (numpy copies) plus time and step."""
        snap = self.state.snapshot()
        snap["time"] = np.array(self.time)
        snap["step"] = np.array(self.steps)
        return snap

    def energy(self) -> dict[str, float]:
        """Kinetic energy [J], translational and rotational, of the active particles."""
        s = self.state.snapshot()
        a = s["active"] != 0
        et = 0.5 * float((s["m"][a] * (s["v"][a] ** 2).sum(1)).sum())
        er = 0.5 * float((s["inertia"][a] * (s["w"][a] ** 2).sum(1)).sum())
        return {"translational": et, "rotational": er, "total": et + er}

    def momentum(self) -> tuple[np.ndarray, np.ndarray]:
        """Total linear momentum [kg m/s] and angular momentum about the origin [kg m^2/s]."""
        s = self.state.snapshot()
        a = s["active"] != 0
        p = (s["m"][a, None] * s["v"][a]).sum(0)
        L = (s["m"][a, None] * np.cross(s["x"][a], s["v"][a])).sum(0) + (s["inertia"][a, None] * s["w"][a]).sum(0)
        return p, L

    def wall_forces(self) -> np.ndarray:
        """Force exerted by the particles on each wall during the last step [N], (walls, 3)."""
        k = len(self.walls.walls)
        return self.wall_force.to_numpy()[:k]


def timed(fn: Callable, *a, **kw) -> tuple[float, object]:
    """Wall-clock seconds of a call, and its result."""
    t0 = _time.perf_counter()
    out = fn(*a, **kw)
    return _time.perf_counter() - t0, out
