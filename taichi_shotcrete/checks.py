"""The time step's bound and the host's run-time checks.

* :func:`check_arguments`, :func:`validate_pairs`, :func:`check_dt`: a simulation's arguments,
  its material pairs and its time step, before the first step;
* :func:`critical_dt`: PFC's estimate of the critical time step from each pair a particle's
  material has, with that pair's damping (bonds included), before the run;
* :class:`StateChecks`: every ``check_every`` steps, NaN/inf in positions and velocities, and
  the time step against the stability limit of each particle with the contacts and bonds it
  has now; both raise a :class:`~taichi_shotcrete.errors.SimulationError` naming the setting.
"""

import math

import numpy as np
import taichi as ti

from .contact.linear import stiffness
from .errors import SettingError, SimulationError

#: [-] the paste links (contacts and bonds with viscosity) a particle is taken to have in the
#: viscous bound of :func:`critical_dt`: a loose random packing's coordination (the scene's
#: deposit has solid fractions 0.3-0.5)
VISCOUS_LINKS = 6


def critical_dt(materials, state) -> tuple[float, int]:
    """PFC-style critical time step estimate and the particle that sets it.

    dt_crit = min_i min_b f_ib min( sqrt(m_i / kn_ib), sqrt(I_i / (ks_ib R_i^2)) ), over the pairs
    b the particle's material has, with kn_ib, ks_ib that pair's stiffness (a bond adds k̄n Ā,
    k̄s Ā, and k̄n Ī against bending) and f_ib = sqrt(1 + beta_b^2) - beta_b its dashpot
    correction (PFC divides the stiffness by f^2; beta_b the larger of the pair's normal and
    shear ratios).  Each pair's damping goes with that pair's stiffness: a stone's stiff,
    lightly damped stone-stone contact and its soft, heavily damped paste contact are two
    bounds, not one stiffest-and-most-damped contact that no pair has.

    Paste viscosity (``contact/viscous.py``: contacts, and bonds while apart) is an explicit
    drag, c = 3 pi eta d*.  On a particle's spin against ``VISCOUS_LINKS`` = N neighbours it
    takes omega (1 - x) a step, x = N c R^2 dt / I (d* = R, an equal partner), stable only
    while x < 2, and less with neighbours that turn the other way.  Each viscous pair adds the
    bound I / (N c R^2) (x = 1; the scene's dt_safety 0.5 runs at x <= 0.5).  Measured (15 mm
    mix, 2.4 kPa bonds, 300 Pa s, x of the smallest mortar ball at the run's step): x = 2.9
    shook the whole deposit off the wall (99.75 % rebound), x = 1.4 shed 0.23 kg (70 %), x =
    0.72 held it (16.6 %).  (inf, -1) with no particle.
    """
    n = state.count
    if n == 0:
        return math.inf, -1
    m = state.m.to_numpy()[:n]
    rr = state.r.to_numpy()[:n]
    inertia = state.inertia.to_numpy()[:n]
    mat = state.mat.to_numpy()[:n]
    act = state.active.to_numpy()[:n]
    best, who = math.inf, -1
    nm = len(materials.materials)
    for a in sorted(set(mat[act != 0].tolist())):
        sel = np.flatnonzero((mat == a) & (act != 0))
        d = np.full(len(sel), np.inf)
        for b in range(nm):
            if not materials.has_pair(a, b):
                continue
            p = materials.pair(a, b)
            if p.emod > 0:
                kn = math.pi * rr[sel] * p.emod  # ball-wall form, the stiffest
                ks = kn / p.kratio
            else:
                kn = np.full(len(sel), p.kn)
                ks = np.full(len(sel), p.ks)
            kn = kn * p.plastic_ratio  # the plastic spring unloads along plastic_ratio x kn
            bond = materials.bond(a, b)
            if bond is not None:
                area = math.pi * (bond.lam * rr[sel]) ** 2
                kn = kn + bond.kn * area
                ks = ks + bond.ks * area
                # rotation against bending: I / (k̄n Ī) expressed as an equivalent ks R^2
                ib = 0.25 * math.pi * (bond.lam * rr[sel]) ** 4
                ks = np.maximum(ks, bond.kn * ib / rr[sel] ** 2)
            beta = max(p.beta, p.beta_s)
            f = math.sqrt(1 + beta * beta) - beta
            with np.errstate(divide="ignore"):
                dtt = np.where(kn > 0, np.sqrt(m[sel] / np.where(kn > 0, kn, 1)), np.inf)
                dtr = np.where(ks > 0, np.sqrt(inertia[sel] / np.where(ks > 0, ks * rr[sel] ** 2, 1)), np.inf)
            d = np.minimum(d, f * np.minimum(dtt, dtr))
            eta = max(p.viscosity, bond.viscosity if bond is not None else 0.0)
            if eta > 0.0:  # the paste's drag on the spin (docstring)
                c = 3.0 * math.pi * eta * rr[sel]
                d = np.minimum(d, inertia[sel] / (VISCOUS_LINKS * c * rr[sel] ** 2))
        k = int(np.argmin(d))
        if d[k] < best:
            best, who = float(d[k]), int(sel[k])
    return best, who


def check_arguments(
    materials, domain, dt, check_every, dt_safety, skin, radius_range, max_neighbors, max_bonds
) -> tuple[np.ndarray, np.ndarray]:
    """The ``Simulation`` arguments, checked before anything is allocated; returns the
    domain's corners (lo, hi) [m]."""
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
    return lo, hi


def validate_pairs(materials, state, walls) -> None:
    """Every material pair that can touch (the particles' and the walls' present) has a contact
    model; raises naming the first missing one."""
    snap_mat = state.mat.to_numpy()[: state.count]
    snap_act = state.active.to_numpy()[: state.count]
    pmats = sorted(set(snap_mat[snap_act != 0].tolist()))
    wmats = sorted({int(walls.mat[k]) for k in range(len(walls.walls))})
    names = materials.names
    for a in pmats:
        for b in pmats + wmats:
            if not materials.has_pair(a, b):
                raise SettingError(
                    f"contacts.{names[min(a, b)]}_{names[max(a, b)]}",
                    None,
                    "contact parameters for every material pair that can touch",
                )


def check_dt(materials, state, dt_requested: float | None) -> None:
    """A requested time step at most the critical estimate (:func:`critical_dt`); with none
    requested, a stiffness to estimate it from."""
    crit, who = critical_dt(materials, state)
    if dt_requested is None:
        if not math.isfinite(crit):
            raise SettingError("dt", None, "a value [s]: no stiffness is set to estimate it from")
        return
    if dt_requested > crit:
        mat = materials.names[int(state.mat[who])]
        raise SettingError(
            "dt",
            dt_requested,
            f"<= {crit:.4g} s, the critical time step estimate",
            f"set by particle {who} ({mat}, R = {float(state.r[who]):.4g} m)",
        )


@ti.data_oriented
class StateChecks:
    """The host's checks of a running simulation (module docstring).

    Args:
        state, walls, tables: the particles, walls and pair tables.
        bonds: the bond store, or None.
    The neighbour lists are set with :meth:`attach` before the first check.
    """

    def __init__(self, state, walls, tables, bonds, capacity: int, real) -> None:
        self.state = state
        self.walls = walls
        self.tables = tables
        self.bonds = bonds
        self.has_bonds = bonds is not None
        self.bad = ti.field(ti.i32, ())
        self.ksum = ti.field(real, capacity)  # total normal stiffness of each particle's contacts [N/m]
        self.n_contacts = ti.field(ti.i32, (2,))
        self.tightest = ti.field(real, ())  # min over particles of 2 sqrt(m / ksum) [s]
        self.tightest_at = ti.field(ti.i32, ())  # the first particle with that limit
        self.nbr = None

    def attach(self, nbr) -> None:
        self.nbr = nbr

    @ti.kernel
    def scan(self) -> ti.i32:
        """Index of the first particle with a non-finite x, v or w (-1 if none); fills ``ksum``
        and ``n_contacts`` (particle-particle, particle-wall overlaps)."""
        st = self.state
        tb = self.tables
        nbr = self.nbr
        self.bad[None] = 2147483647
        self.n_contacts[0] = 0
        self.n_contacts[1] = 0
        for i in range(st.n_used[None]):
            self.ksum[i] = 0.0
        for i in range(st.n_used[None]):
            if st.active[i] != 0:
                ok = True
                for c in ti.static(range(3)):
                    for a in ti.static([st.x[i][c], st.v[i][c], st.w[i][c]]):
                        if ti.math.isnan(a) or ti.math.isinf(a):
                            ok = False
                if not ok:
                    ti.atomic_min(self.bad[None], i)
        for i in range(st.n_used[None]):
            if st.active[i] != 0:
                ai = st.mat[i]
                for k in range(nbr.nbr_n[i]):
                    j = nbr.nbr[i, k]
                    gap = (st.x[j] - st.x[i]).norm() - st.r[i] - st.r[j]
                    if st.active[j] != 0 and gap < 0.0:
                        aj = st.mat[j]
                        kn, ks = stiffness(
                            tb.kn[ai, aj],
                            tb.ks[ai, aj],
                            tb.emod[ai, aj],
                            tb.kratio[ai, aj],
                            st.r[i],
                            st.r[j],
                            False,
                        )
                        self.ksum[i] += kn
                        self.ksum[j] += kn
                        self.n_contacts[0] += 1
                for w in range(self.walls.count[None]):
                    sd, n, q = self.walls.surface(w, st.x[i])
                    if self.walls.reaches(sd, st.r[i]):
                        aw = self.walls.mat[w]
                        kn, ks = stiffness(
                            tb.kn[ai, aw],
                            tb.ks[ai, aw],
                            tb.emod[ai, aw],
                            tb.kratio[ai, aw],
                            st.r[i],
                            st.r[i],
                            True,
                        )
                        self.ksum[i] += kn
                        self.n_contacts[1] += 1
                if ti.static(self.has_bonds):
                    self.bonds.add_stiffness(i, self.ksum)
        out = -1
        if self.bad[None] != 2147483647:
            out = self.bad[None]
        return out

    @ti.kernel
    def tightest_limit(self):
        """``tightest`` = the smallest stability limit 2 sqrt(m_i / ksum_i) over the particles
        with contacts (inf if none), from the last :meth:`scan`; ``tightest_at`` = the first
        particle with it (-1 if none)."""
        st = self.state
        self.tightest[None] = ti.math.inf
        self.tightest_at[None] = 2147483647
        for i in range(st.n_used[None]):
            if self.ksum[i] > 0.0:
                ti.atomic_min(self.tightest[None], 2.0 * ti.sqrt(st.m[i] / self.ksum[i]))
        for i in range(st.n_used[None]):
            if self.ksum[i] > 0.0 and 2.0 * ti.sqrt(st.m[i] / self.ksum[i]) == self.tightest[None]:
                ti.atomic_min(self.tightest_at[None], i)
        if self.tightest_at[None] == 2147483647:
            self.tightest_at[None] = -1

    def check(self, steps: int, time: float, dt: float) -> None:
        """NaN/inf and dt against the contacts' total stiffness; raises on either.

        The stability limit of the central-difference scheme for a particle against the
        contacts it has is dt < 2 sqrt(m / sum kn); above it the run raises.
        """
        bad = self.scan()
        st = self.state
        if bad >= 0:
            raise SimulationError(
                f"step {steps} (t = {time:.6g} s): particle {bad} has a non-finite "
                f"position or velocity (x = {tuple(st.x[bad])}); lower setting 'dt' "
                f"(now {dt:.4g} s) or check the contact parameters"
            )
        self.tightest_limit()
        lim, i = float(self.tightest[None]), int(self.tightest_at[None])
        if dt > lim:
            raise SimulationError(
                f"step {steps} (t = {time:.6g} s): setting 'dt' = {dt:.4g} s "
                f"exceeds the stability limit {lim:.4g} s of particle {i} against its "
                f"contacts (total stiffness {float(self.ksum[i]):.4g} N/m); lower 'dt'"
            )

    def contacts(self) -> tuple[int, int]:
        """(particle-particle overlaps, particle-wall overlaps) now."""
        self.scan()
        return int(self.n_contacts[0]), int(self.n_contacts[1])
