"""The :class:`Simulation`: particles, walls, a list of force terms, a step loop, writers.

One step, in order (HOOMD-style operations list):

1. rebuild the Verlet lists if any particle moved more than skin/2 since the last build,
   relative to the lists' common drift (``neighbor/grid.py``);
2. per owner particle (``contact/pairs.py``): its particle-particle contacts (the law of
   ``contact/linear.py`` and the contact terms of ``contact/__init__.py`` ``TERMS``; the
   partner's share by atomic add), its particle-wall contacts, its bonds
   (``contact/bonds.py``), and every force term in :attr:`Simulation.forces` (gravity,
   drag, ...), each adding into ``f``;
3. integration with local damping (``integrate.py``); particles leaving the domain box are
   removed and counted with their mass; ``f`` and ``t`` are cleared;
4. every ``check_every`` steps the host checks NaN/inf and the time step against the
   stiffness of the contacts present (``checks.py``); writers fire on their simulated-time
   cadence.

There is one step path: :meth:`Simulation.step` advances in chunks that end at the next
check or writer time.  A chunk runs either as one kernel launch that steps many times in the
calling thread (``serial`` and ``fused``: no thread-pool launches, the choice for small sets)
or as a launch per phase (lists, forces, integration) that the thread pool spreads over the
cores; both do the same arithmetic in the same order (bitwise equal on one thread).

Structure (capacities, number of wall slots, which force and contact terms) is fixed when the
simulation is built; numbers (dt, stiffnesses, friction, damping, gravity) live in fields and
can change between runs without recompiling.

This file is longer than 500 lines because :class:`Simulation` is the engine's whole public
face (set-up, the step path, bonds, queries) in one class; what it runs lives in
``contact/``, ``checks.py``, ``integrate.py`` and ``neighbor/``.
"""

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import taichi as ti

from . import runtime
from .checks import StateChecks, check_arguments, check_dt, critical_dt, validate_pairs
from .contact import TERMS
from .contact.bonds import BondStore
from .contact.pairs import ContactLoops
from .contact.tables import PairTables
from .errors import SettingError, SimulationError
from .integrate import advance
from .materials import MaterialTable
from .neighbor.grid import NeighborSearch
from .state import ParticleState
from .walls import Cone, Plane, WallSet


@dataclass
class _Writer:
    fn: Callable
    every: float
    next_time: float


#: [m/s] ``sleep``: a sleeper touched faster than this wakes (``set_wake_speed`` changes it)
DEFAULT_WAKE_SPEED = 0.1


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
        plastic: compile in the plastic normal spring (``contact/plastic.py``); ``None``: when a
            pair of the table has ``plastic_ratio`` > 1 (its values may then change at run time).
        viscous: compile in the paste-viscosity term (``contact/viscous.py``); ``None``: when a
            pair of the table has ``viscosity`` > 0 (its values may then change at run time).
        sleep: compile in sleeping particles (``contact/sleep.py``): :meth:`put_to_sleep` stops
            particles at rest (not integrated; contacts and bonds between two sleepers skipped;
            a sleeper's walls and body forces not computed); one touched by an awake particle
            faster than :meth:`set_wake_speed` wakes.  The walls' reported force then leaves
            out the sleepers' wall contacts.
        keep_force: compile in ``state.f_last``, each particle's force of its last step before
            damping (the scene's sleep rule asks for balance with it); off, the step does not
            store it.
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
        plastic: bool | None = None,
        sleep: bool = False,
        viscous: bool | None = None,
        keep_force: bool = False,
    ) -> None:
        runtime.ensure_init()
        self.real = runtime.real()
        lo, hi = check_arguments(
            materials, domain, dt, check_every, dt_safety, skin, radius_range, max_neighbors, max_bonds
        )
        self.max_bonds = max_bonds
        rt = runtime.current()
        self.serial = (
            bool(serial)
            if serial is not None
            else (capacity <= 4000 or (rt is not None and rt.threads == 1 and rt.arch == "cpu"))
        )
        self.fused = True  # serial mode: many steps per launch (False: a launch per phase)
        self.materials = materials
        self.lo_host, self.hi_host = lo, hi
        self.dt_requested = dt
        self.dt_safety = dt_safety
        self.radius_range = radius_range
        self.skin_requested = skin
        self.max_neighbors = max_neighbors
        self.split_ratio = split_ratio
        self.check_every = check_every

        r = self.real
        nw = max(max_walls, 1)
        self.sleep = bool(sleep)
        self.keep_force = bool(keep_force)
        self.state = ParticleState(capacity, r, sleep=self.sleep, keep_force=self.keep_force)
        self.wake_speed = ti.field(r, ()) if self.sleep else None  # [m/s]
        self.walls = WallSet(max_walls, r)
        self.tables = PairTables(materials.max_materials, r)
        self.dt = ti.field(r, ())
        self.lo = ti.Vector.field(3, r, ())
        self.hi = ti.Vector.field(3, r, ())
        self.wall_force = ti.Vector.field(3, r, nw)  # force of the particles on each wall, last step [N]
        self.wall_acc = ti.Vector.field(3, r, nw)  # ... accumulated during this step
        self.rebuild = ti.field(ti.i32, ())
        self.n_builds = ti.field(ti.i32, ())
        self.removed_n = ti.field(ti.i32, ())
        self.removed_m = ti.field(r, ())
        bounded, form_rules = BondStore.needs(materials)  # compiled in only when the table has them
        self.bond_store = (
            BondStore(
                self.state,
                self.walls,
                self.wall_acc,
                capacity,
                max_bonds,
                materials.max_materials,
                r,
                bounded=bounded,
                form_rules=form_rules,
                wake_speed=self.wake_speed,
                **BondStore.options_needed(materials),
            )
            if max_bonds > 0
            else None
        )
        # a contact term is compiled in only when the table needs it (rolling resistance costs
        # ~20 % of the pair loop even when zero); its values can still change at run time
        wanted = {"rolling": rolling, "viscous": viscous}
        self.terms = [
            T(self.state, self.tables, self.wall_acc, self.walls)
            for name, T in TERMS.items()
            if (wanted.get(name) if wanted.get(name) is not None else T.needed(materials))
        ]
        self.rolling = any(isinstance(t, TERMS["rolling"]) for t in self.terms)
        self.viscous = any(isinstance(t, TERMS["viscous"]) for t in self.terms)
        self.plastic = bool(plastic) if plastic is not None else PairTables.needs_plastic(materials)
        self.contact_loops = ContactLoops(
            self.state,
            self.walls,
            self.tables,
            self.wall_acc,
            self.bond_store,
            self.terms,
            capacity,
            max_walls,
            r,
            plastic=self.plastic,
            wake_speed=self.wake_speed,
        )
        self.checks = StateChecks(self.state, self.walls, self.tables, self.bond_store, capacity, r)

        self.nbr: NeighborSearch | None = None
        self.forces: list = []
        self.body_terms: list = []  # terms with a per-particle @ti.func force(sim, i)
        self.kernel_terms: list = []  # terms with their own kernel apply(sim)
        self.writers: list[_Writer] = []
        self.time = 0.0
        self.steps = 0
        self.prepared = False
        self.list_drift = None
        # written once every field is declared (DenseGrid.write_values says why)
        self.lo[None] = lo
        self.hi[None] = hi
        if self.sleep:
            self.wake_speed[None] = DEFAULT_WAKE_SPEED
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
        that launches its own kernel adding into ``state.f`` (then every step runs a launch
        per phase).  Terms are structure: add them before the first step.
        """
        if self.prepared:
            raise SettingError(
                "forces",
                type(term).__name__,
                "force terms added before the first step (they are compiled in)",
            )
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

    def set_list_drift(self, drift) -> None:
        """Fix the Verlet lists' common drift [m/s] instead of taking it from the particles at
        each build (a multi-process run sets one drift for every process, ``slabs.py``); call
        before the first step."""
        self.list_drift = np.asarray(drift, dtype=float).reshape(3)

    def set_materials(self, materials: MaterialTable) -> None:
        """Run on with another table of the same materials (same names, in the same order):
        its numbers are pushed into the fields, nothing recompiles."""
        if materials.names != self.materials.names or materials.max_materials != self.materials.max_materials:
            raise SettingError(
                "materials",
                materials.names,
                f"the materials the simulation was built with: {', '.join(self.materials.names)}",
            )
        self.materials = materials
        self.push_parameters()

    def push_parameters(self) -> None:
        """Copy the material table into the Taichi fields (no recompilation)."""
        self.tables.push(self.materials, self.rolling, self.plastic, self.viscous)
        if self.bond_store is not None:
            self.bond_store.push(self.materials, runtime.np_real())

    def critical_dt(self) -> tuple[float, int]:
        """PFC-style critical time step estimate and the particle that sets it (``checks.py``)."""
        return critical_dt(self.materials, self.state)

    def _check_dt(self) -> None:
        check_dt(self.materials, self.state, self.dt_requested)

    def prepare(self) -> None:
        """Validate and build everything needed to step (called by the first step)."""
        if self.prepared:
            return
        n = self.state.count
        if n == 0:
            raise SettingError("particles", 0, "at least one particle before stepping")
        validate_pairs(self.materials, self.state, self.walls)
        self.push_parameters()
        self._check_dt()
        crit, _ = self.critical_dt()
        self.dt[None] = self.dt_requested if self.dt_requested is not None else self.dt_safety * crit
        rr = self.state.r.to_numpy()[:n]
        r_min, r_max = self.radius_range if self.radius_range is not None else (rr.min(), rr.max())
        if rr.min() < r_min * (1 - 1e-9) or rr.max() > r_max * (1 + 1e-9):
            raise SettingError(
                "radius_range", (r_min, r_max), f"a range covering {rr.min():.4g}..{rr.max():.4g} m"
            )
        skin = self.skin_requested if self.skin_requested is not None else r_min
        self.nbr = NeighborSearch(
            self.state,
            self.lo_host,
            self.hi_host,
            r_min,
            r_max,
            skin,
            self.max_neighbors,
            self.split_ratio,
            self.real,
            serial=self.serial,
            plastic=self.plastic,
        )
        if self.list_drift is not None:
            self.nbr.drift_auto[None] = 0
            self.nbr.drift[None] = self.list_drift
        self.contact_loops.attach(self.nbr)
        self.checks.attach(self.nbr)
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
        """Advance ``n`` steps, in chunks that end at each host check and writer time."""
        if not self.prepared:
            self.prepare()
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
            done = self._advance(k, dt)
            left -= done
            if done < k:  # a rebuild found more candidates than slots
                self._build()  # raises with the particle and the size needed
            self._after_step()

    def _advance(self, k: int, dt: float) -> int:
        """Take ``k`` steps: one fused launch, or a launch per phase and step (module
        docstring); returns the steps done (fewer when a fused rebuild found more neighbour
        candidates than slots)."""
        if self.serial and self.fused and not self.kernel_terms:
            done = int(self._steps_serial(k))
            self.nbr.builds += int(self.n_builds[None])
            for _ in range(done):
                self.steps += 1
                self.time += dt
            return done
        for _ in range(k):
            if self.rebuild[None] != 0:
                self._build()
            self._forces()
            for term in self.kernel_terms:
                term.apply(self)
            self._integrate()
            self.steps += 1
            self.time += dt
        return k

    @staticmethod
    def _writer_due(wr: _Writer, t: float) -> bool:
        return t >= wr.next_time - 1e-12 * max(1.0, t)

    def _after_step(self) -> None:
        """Host checks every ``check_every`` steps, then the writers that are due."""
        if self.steps % self.check_every == 0:
            self.check()
            if self.bond_store is not None:
                self.bond_store.check_capacity(self.steps)
        for wr in self.writers:
            if self._writer_due(wr, self.time):
                wr.fn(self)
                wr.next_time = self.time + wr.every if wr.every > 0 else self.time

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
                advance(self, i)
            self.nbr.tau[None] += self.dt[None]
        return ok

    def run(
        self,
        steps: int | None = None,
        until: float | None = None,
        progress: bool = False,
        status: Callable | None = None,
        chunk: int = 200,
    ) -> None:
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
        """All forces of one step in one loop over particles (``_force_one``)."""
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
        """Owner i's contacts (partner's share by atomic add), walls, bonds, and every body-force
        term's ``force(sim, i)``; a sleeper (``sleep``) only its contacts and bonds with awake
        particles (the loops skip the rest)."""
        if self.state.active[i] != 0:
            dt = self.dt[None]
            fi, mi = self.contact_loops.particle_forces(i, dt)
            if ti.static(self.sleep):
                if self.state.asleep[i] == 0:
                    fi, mi = self._own_forces(i, dt, fi, mi)
                elif ti.static(self.max_bonds > 0):
                    fb, mb = self.bond_store.forces_of(i, dt)
                    fi += fb
                    mi += mb
            else:
                fi, mi = self._own_forces(i, dt, fi, mi)
            self.state.f[i] += fi
            self.state.t[i] += mi

    @ti.func
    def _own_forces(self, i, dt, fi, mi):
        """``fi``, ``mi`` plus particle i's wall contacts, bonds and body-force terms."""
        if ti.static(self.walls.capacity > 0):
            fw, mw = self.contact_loops.wall_forces(i, dt)
            fi += fw
            mi += mw
        if ti.static(self.max_bonds > 0):
            fb, mb = self.bond_store.forces_of(i, dt)
            fi += fb
            mi += mb
        for term in ti.static(self.body_terms):
            fi += term.force(self, i)
        return fi, mi

    @ti.kernel
    def _integrate(self):
        nw = self.walls.count[None]
        n = ti.max(self.state.n_used[None], nw)
        if ti.static(self.serial):
            if n >= 0:
                for i in range(n):
                    advance(self, i)
        else:
            for i in range(n):
                advance(self, i)
        self.nbr.tau[None] += self.dt[None]  # after the loop: one clock for every particle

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

    # ------------------------------------------------------------------ bonds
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
        formed = self.bond_store.install(self.nbr, gap_min, gap_max)
        self.bond_store.check_capacity(self.steps)
        return formed

    def bond_counts(self) -> dict[str, int]:
        """Bonds formed so far, intact now, and broken in tension / shear so far."""
        if self.bond_store is None:
            return {"formed": 0, "intact": 0, "broken_tension": 0, "broken_shear": 0}
        return self.bond_store.counts()

    def bonds(self) -> dict[str, np.ndarray]:
        """Every bond slot in use: owner, partner (-(w+1) for wall w), state, F̄n [N], F̄s [N],
        M̄t [N m], M̄b [N m] (force and moments on the partner)."""
        if self.bond_store is None:
            z = np.zeros(0, dtype=np.int64)
            return {
                "owner": z,
                "partner": z,
                "state": z,
                "fn": np.zeros(0),
                "fs": np.zeros((0, 3)),
                "mt": np.zeros(0),
                "mb": np.zeros((0, 3)),
            }
        return self.bond_store.export(self.state.count)

    def fix(self, indices, fixed: bool = True) -> None:
        """Prescribe the velocity of particles: fixed ones move with their current v and w,
        ignoring forces (for loading tests)."""
        arr = self.state.fixed.to_numpy()
        arr[np.asarray(indices, dtype=np.int64)] = int(fixed)
        self.state.fixed.from_numpy(arr)

    # ------------------------------------------------------------------ sleeping (``sleep``)
    def set_wake_speed(self, speed: float) -> None:
        """A sleeper touched by an awake particle faster than ``speed`` [m/s] wakes."""
        self._need_sleep("set_wake_speed")
        if not (math.isfinite(speed) and speed > 0.0):
            raise SettingError("wake_speed", speed, "a finite speed > 0 [m/s]")
        self.wake_speed[None] = speed

    def put_to_sleep(self, indices) -> int:
        """Stop the active particles ``indices`` (their velocities zeroed) until something wakes
        them; returns how many sleep now."""
        self._need_sleep("put_to_sleep")
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        flags = self.state.asleep.to_numpy()
        flags[idx] = 1
        flags &= self.state.active.to_numpy() != 0
        for fld in (self.state.v, self.state.w):
            arr = fld.to_numpy()
            arr[flags != 0] = 0.0
            fld.from_numpy(arr)
        self.state.asleep.from_numpy(flags.astype(np.int32))
        return int(flags.sum())

    def asleep(self) -> np.ndarray:
        """Which of the used slots sleep (all False without ``sleep``)."""
        n = self.state.count
        if not self.sleep:
            return np.zeros(n, dtype=bool)
        return self.state.asleep.to_numpy()[:n] != 0

    def wake_all(self) -> None:
        if self.sleep:
            self.state.asleep.fill(0)

    def _need_sleep(self, what: str) -> None:
        if not self.sleep:
            raise SettingError(what, None, "a Simulation built with sleep=True")

    # ------------------------------------------------------------------ checks and queries
    def check(self) -> None:
        """Host-side checks: NaN/inf and dt against the contacts' total stiffness (``checks.py``)."""
        self.checks.check(self.steps, self.time, float(self.dt[None]))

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
        return self.checks.contacts()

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
        L = (s["m"][a, None] * np.cross(s["x"][a], s["v"][a])).sum(0) + (
            s["inertia"][a, None] * s["w"][a]
        ).sum(0)
        return p, L

    def wall_forces(self) -> np.ndarray:
        """Force exerted by the particles on each wall during the last step [N], (walls, 3)."""
        k = len(self.walls.walls)
        return self.wall_force.to_numpy()[:k]
