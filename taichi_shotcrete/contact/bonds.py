"""The bond store: parallel-bond parameters per material pair, bond slots per particle, how
bonds form, the bond loop, installation and counts.

The law is ``contact/parallel_bond.py`` (Potyondy & Cundall 2004, ``docs/physics.md`` §2).

Storage.  Each bond is kept by its owner particle in one of ``max_bonds`` slots (checked:
a particle that needs more raises naming the setting).  A slot holds the partner (a particle
index j >= 0, or -(w + 1) for wall w), its status (``INTACT``, ``BROKEN_TENSION``,
``BROKEN_SHEAR``) and the bond's force and moments on the partner: F̄n [N], F̄s [N],
M̄t [N m], M̄b [N m].

Table.  One field per :class:`~taichi_shotcrete.materials.ParallelBond` attribute, indexed
``[material_a, material_b]``: ``kn``, ``ks`` [Pa/m], ``ten``, ``coh`` [Pa], ``lam`` [-],
``mcf`` [-], ``form_on_contact`` (0/1), and ``tan_fa`` = tan(``fa_deg``) [-]; ``on`` is 1 for
a pair that bonds.

Formation.  A bond forms (forces from zero) when a pair whose ``form_on_contact`` is 1 is
in contact and both particles are ``bondable`` (``ParticleState.bondable``; a wall always
is), unless the owner already has a slot with that partner (intact, or broken and still
touching), or by :meth:`BondStore.install` (PFC ``bond gap``).  A broken bond is forgotten
once its pieces separate.  With ``form_min_overlap`` > 0 the contact must be pressed to that
overlap (a share of R_min) first; with ``form_to_anchored`` the partner must be a wall or an
anchored particle (``ParticleState.anchored``: bonded to a wall through intact bonds), and
both pieces are anchored once bonded.  The host refreshes the anchored set from the intact
bonds (:meth:`BondStore.refresh_anchored`), so a piece whose bonds broke is no longer one.

Bounds.  A bond with ``max_gap`` g > 0 breaks (``BROKEN_GAP``) when its surfaces are more than
g R_min apart, whatever its force.  A bond with ``arm_at_contact`` has its moment arm end at the
contact point, R_A n, while the pieces are apart (otherwise the arm grows with the gap,
(R_A + gap/2) n).  (A rupture stretch is a choice of k̄n, made where the table is built:
``ParallelBond.with_rupture_stretch``.)  Bounds and formation rules are compiled in only when the
material table has them (``bounded``, ``form_rules``), so a table without them runs the same
kernels as before they existed.  A bond that ``yields`` (a bound, compiled in with the others)
is held on its strength envelope (``bond_yield``) instead of breaking, and breaks only at its
maximum gap.  A bond with ``viscosity`` > 0 adds the paste's drag on its pieces while they are
apart (``contact/viscous.py`` ``paste_drag``; compiled in only when the table has it, ``viscous``).
A bond that is a ``hinge`` carries no moment (``parallel_bond.py``, "Hinge"; compiled in only
when the table has one, ``hinged``).

Maturing.  A bond with ``mature_s`` T > 0 (it must yield) is born weak: its strengths σ̄_c and c̄
grow from zero in proportion to its age, σ̄_c(t) = σ̄_c min(1, t/T), the paste's adhesion
building up while the pieces stay pressed together (compiled in only when the table has it,
``maturing``).  Each slot keeps its share grown, g = min(1, t/T) (``grown``; a sleeper's bonds
grow too); bonds installed at launch (:meth:`BondStore.install`) are grown at once.
"""

import math

import numpy as np
import taichi as ti

from ..materials import MaterialTable
from .bond_host import BondHost
from .parallel_bond import (
    BROKEN_GAP,
    INTACT,
    bond_failure,
    bond_geometry,
    bond_stresses,
    bond_update,
    bond_yield,
)
from .sleep import wake_on_touch
from .viscous import paste_drag

#: the table's fields that come straight from ``ParallelBond`` attributes of the same name
TABLE_KEYS = ("kn", "ks", "ten", "coh", "lam", "mcf", "max_gap", "form_min_overlap", "viscosity", "mature_s")
#: the table's 0/1 fields that come straight from ``ParallelBond`` flags of the same name
FLAG_KEYS = ("form_on_contact", "form_to_anchored", "arm_at_contact", "yields", "hinge")
#: options compiled in only when a table's bond has them: the store's flag, the bond's test, and
#: for the refusal of a table that asks for one from a store built without it the TOML key, the
#: value asked for, the value there and what the store lacks
COMPILED_OPTIONS = (
    ("viscous", lambda b: b.viscosity > 0, "pb_viscosity", "> 0", "0", "the bonds' viscosity", "it"),
    ("hinged", lambda b: b.hinge, "pb_hinge", "true", "false", "hinged bonds", "them"),
    ("maturing", lambda b: b.mature_s > 0, "pb_mature_s", "> 0", "0", "maturing bonds", "them"),
)


@ti.data_oriented
class BondStore(BondHost):
    """Bond parameters, slots and loops for ``capacity`` particles (module docstring).

    Args:
        state: the particles (:class:`~taichi_shotcrete.state.ParticleState`).
        walls: the walls (:class:`~taichi_shotcrete.walls.WallSet`).
        wall_acc: the walls' force accumulators ((walls, 3) field): a particle-wall bond adds
            its force on the wall there.
        max_bonds: slots per owner particle (>= 1).
        n_mat: materials of the pair table.
    """

    def __init__(
        self,
        state,
        walls,
        wall_acc,
        capacity: int,
        max_bonds: int,
        n_mat: int,
        real,
        bounded: bool = False,
        form_rules: bool = False,
        wake_speed=None,
        viscous: bool = False,
        hinged: bool = False,
        maturing: bool = False,
    ) -> None:
        self.sleep = wake_speed is not None  # sleeping compiled in (sleep.py)
        self.viscous = bool(viscous)  # the paste's drag across bonds compiled in (viscous.py)
        self.hinged = bool(hinged)  # bonds that carry no moment compiled in (parallel_bond.py)
        self.maturing = bool(maturing)  # bonds whose strength grows with their age compiled in
        self.wake_speed = wake_speed
        self.bounded = bool(bounded)  # rupture stretch and maximum gap compiled in
        self.form_rules = bool(form_rules)  # minimum overlap and anchoring compiled in
        self.state = state
        self.walls = walls
        self.wall_acc = wall_acc
        self.max_bonds = max_bonds
        self.n_mat = n_mat
        for k in (*TABLE_KEYS, "tan_fa"):
            setattr(self, k, ti.field(real, (n_mat, n_mat)))
        for k in ("on", *FLAG_KEYS):
            setattr(self, k, ti.field(ti.i32, (n_mat, n_mat)))
        nb = max(max_bonds, 1)
        self.n_used = ti.field(ti.i32, capacity)
        self.partner = ti.field(ti.i32, (capacity, nb))
        self.status = ti.field(ti.i32, (capacity, nb))
        self.fn = ti.field(real, (capacity, nb))
        self.fs = ti.Vector.field(3, real, (capacity, nb))
        self.mt = ti.field(real, (capacity, nb))
        self.mb = ti.Vector.field(3, real, (capacity, nb))
        self.grown = ti.field(real, (capacity, nb)) if self.maturing else None  # share of strength [-]
        self.need = ti.field(ti.i32, ())
        self.worst = ti.field(ti.i32, ())
        self.formed = ti.field(ti.i32, ())
        self.broken = ti.field(ti.i32, (5,))
        self.intact = ti.field(ti.i32, ())

    # ------------------------------------------------------------------ table
    @staticmethod
    def table_bonds(materials: MaterialTable) -> list:
        """The table's bonds, one per bonding pair."""
        n = len(materials.materials)
        bonds = [materials.bond(i, j) for i in range(n) for j in range(i, n)]
        return [b for b in bonds if b is not None]

    @staticmethod
    def needs(materials: MaterialTable) -> tuple[bool, bool]:
        """(bounds, formation rules): what a table's bonds need compiled in."""
        bonds = BondStore.table_bonds(materials)
        return (
            any(b.max_gap > 0 or b.arm_at_contact or b.yields for b in bonds),
            any(b.form_min_overlap > 0 or b.form_to_anchored for b in bonds),
        )

    @staticmethod
    def options_needed(materials: MaterialTable) -> dict[str, bool]:
        """For each of ``COMPILED_OPTIONS`` (the constructor's ``viscous``, ``hinged``,
        ``maturing``): does a bond of the table have it?"""
        bonds = BondStore.table_bonds(materials)
        return {flag: any(test(b) for b in bonds) for flag, test, *_ in COMPILED_OPTIONS}

    def push(self, materials: MaterialTable, np_real) -> None:
        """Copy the material table's bond parameters in (no recompilation)."""
        from ..errors import SettingError

        bounded, rules = self.needs(materials)
        if (bounded and not self.bounded) or (rules and not self.form_rules):
            raise SettingError(
                "bonds",
                "rupture_stretch / max_gap / yields / form_min_overlap / form_to_anchored",
                "0 here: this simulation was built without bond bounds or formation rules (they "
                "are compiled in only when the table has them before the Simulation is built)",
            )
        needed = self.options_needed(materials)
        for flag, _, key, asked, off, what, pronoun in COMPILED_OPTIONS:
            if needed[flag] and not getattr(self, flag):
                raise SettingError(
                    key,
                    asked,
                    f"{off} here: this simulation was built without {what} (compiled in only when the "
                    f"table has {pronoun} before the Simulation is built)",
                )
        M = self.n_mat
        pb = {k: np.zeros((M, M), dtype=np_real) for k in (*TABLE_KEYS, "tan_fa")}
        flags = {k: np.zeros((M, M), dtype=np.int32) for k in ("on", *FLAG_KEYS)}
        nm = len(materials.materials)
        for i in range(nm):
            for j in range(nm):
                b = materials.bond(i, j)
                if b is None:
                    continue
                flags["on"][i, j] = 1
                for k in FLAG_KEYS:
                    flags[k][i, j] = int(getattr(b, k))
                for k in TABLE_KEYS:
                    pb[k][i, j] = getattr(b, k)
                pb["tan_fa"][i, j] = math.tan(math.radians(b.fa_deg))
        for k, arr in (*pb.items(), *flags.items()):
            getattr(self, k).from_numpy(arr)

    # ------------------------------------------------------------------ formation
    @ti.func
    def on_contact(self, i, j, ai, aj, gap, rmin):
        """A contact of owner i with partner j (particle, or -(w+1) for wall w) of materials
        ai, aj, at surface gap ``gap`` <= 0 [m], R_min ``rmin`` [m]: bond them if the pair forms
        bonds on contact (and, with formation rules, the contact is pressed enough and the
        partner is a wall or anchored)."""
        if self.form_on_contact[ai, aj] != 0:
            if ti.static(self.form_rules):
                ok = -gap >= self.form_min_overlap[ai, aj] * rmin
                if ok and self.form_to_anchored[ai, aj] != 0:
                    ok = j < 0 or self.state.anchored[i] != 0 or self.state.anchored[j] != 0
                if ok:
                    before = self.formed[None]
                    self.form(i, j, 0.0)
                    if self.form_to_anchored[ai, aj] != 0 and self.formed[None] != before:
                        self.state.anchored[i] = 1
                        if j >= 0:
                            self.state.anchored[j] = 1
            else:
                self.form(i, j, 0.0)

    @ti.func
    def form(self, i, j, grown):
        """Give owner i a bond with partner j unless it has one (intact, or broken and still
        touching) or either is not ``bondable``.  Forces start at zero; a maturing bond's
        strength at the share ``grown`` of its full one."""
        found = self.state.bondable[i] == 0 or (j >= 0 and self.state.bondable[j] == 0)
        for s in range(self.n_used[i]):
            if self.partner[i, s] == j:
                found = True
        if not found:
            s = self.n_used[i]
            if s < self.max_bonds:
                self.partner[i, s] = j
                self.status[i, s] = INTACT
                self.fn[i, s] = 0.0
                self.fs[i, s] = ti.Vector([0.0, 0.0, 0.0])
                self.mt[i, s] = 0.0
                self.mb[i, s] = ti.Vector([0.0, 0.0, 0.0])
                if ti.static(self.maturing):
                    self.grown[i, s] = grown
                self.n_used[i] = s + 1
                self.formed[None] += 1
            else:
                if s + 1 > self.need[None]:
                    self.worst[None] = i
                ti.atomic_max(self.need[None], s + 1)

    # ------------------------------------------------------------------ the bond loop
    @ti.func
    def forces_of(self, i, dt):
        """Forces and moments of owner i's bonds on i (partner's share by atomic add)."""
        st = self.state
        fi = ti.Vector([0.0, 0.0, 0.0])
        mi = ti.Vector([0.0, 0.0, 0.0])
        xi = st.x[i]
        ri = st.r[i]
        ai = st.mat[i]
        s = 0
        while s < self.n_used[i]:
            j = self.partner[i, s]
            if ti.static(self.sleep):  # a sleeper's bond to a sleeper or a wall: no force changes
                if st.asleep[i] != 0 and (j < 0 or st.asleep[j] != 0):
                    if ti.static(self.maturing):  # it still grows
                        aw = 0
                        if j < 0:
                            aw = self.walls.mat[-j - 1]
                        else:
                            aw = st.mat[j]
                        self._grow(i, s, ai, aw, dt)
                    s += 1
                    continue
            n = ti.Vector([0.0, 0.0, 1.0])
            gap = 0.0
            arm_i = ti.Vector([0.0, 0.0, 0.0])
            arm_j = ti.Vector([0.0, 0.0, 0.0])
            vrel = ti.Vector([0.0, 0.0, 0.0])
            wrel = -st.w[i]
            rmin = ri
            aj = 0
            alive = True
            if j >= 0:
                alive = st.active[j] != 0
                dx = st.x[j] - xi
                d = dx.norm()
                if d > 0.0:
                    n = dx / d
                gap = d - ri - st.r[j]
                garm = gap
                if ti.static(self.bounded):
                    garm = self._arm_gap(gap, ai, st.mat[j])
                arm_i = (ri + 0.5 * garm) * n
                arm_j = arm_i - dx
                vrel = (st.v[j] + st.w[j].cross(arm_j)) - (st.v[i] + st.w[i].cross(arm_i))
                if ti.static(self.sleep):
                    wake_on_touch(st, i, j, vrel, self.wake_speed[None])
                wrel = st.w[j] - st.w[i]
                rmin = ti.min(ri, st.r[j])
                aj = st.mat[j]
            else:
                w = -j - 1
                sd, nw, q = self.walls.surface(w, xi)
                n = nw
                gap = sd - ri
                garm = gap
                if ti.static(self.bounded):
                    garm = self._arm_gap(gap, ai, self.walls.mat[w])
                arm_i = (ri + 0.5 * garm) * n
                vrel = self.walls.vel[w] - (st.v[i] + st.w[i].cross(arm_i))
                aj = self.walls.mat[w]
            remove = not alive
            if alive and self.status[i, s] == INTACT:
                rbar = self.lam[ai, aj] * rmin
                area, inertia, polar = bond_geometry(rbar)
                fn, fs, mt, mb = bond_update(
                    n,
                    vrel,
                    wrel,
                    dt,
                    self.fn[i, s],
                    self.fs[i, s],
                    self.mt[i, s],
                    self.mb[i, s],
                    self.kn[ai, aj],
                    self.ks[ai, aj],
                    area,
                    inertia,
                    polar,
                )
                if ti.static(self.hinged):
                    if self.hinge[ai, aj] != 0:  # a pin: the pieces turn freely (parallel_bond.py)
                        mt = 0.0
                        mb = ti.Vector([0.0, 0.0, 0.0])
                mcf, ten, coh, tan_fa = (
                    self.mcf[ai, aj],
                    self.ten[ai, aj],
                    self.coh[ai, aj],
                    self.tan_fa[ai, aj],
                )
                if ti.static(self.maturing):  # a young bond holds a share of its strength
                    g = self._grow(i, s, ai, aj, dt)
                    ten *= g
                    coh *= g
                mode = 0
                yields = False
                if ti.static(self.bounded):
                    yields = self.yields[ai, aj] != 0
                if yields:  # held on the envelope, never broken by its stresses
                    fn, fs, mt, mb = bond_yield(
                        fn, fs, mt, mb, rbar, area, inertia, polar, mcf, ten, coh, tan_fa
                    )
                else:
                    sigma, tau = bond_stresses(fn, fs, mt, mb, rbar, area, inertia, polar, mcf)
                    mode = bond_failure(sigma, tau, fn, area, ten, coh, tan_fa)
                if ti.static(self.bounded):
                    mg = self.max_gap[ai, aj]
                    if mode == 0 and mg > 0.0 and gap > mg * rmin:
                        mode = BROKEN_GAP
                if mode != 0:
                    self.status[i, s] = mode
                    self.broken[mode] += 1
                    fn = 0.0
                    fs = ti.Vector([0.0, 0.0, 0.0])
                    mt = 0.0
                    mb = ti.Vector([0.0, 0.0, 0.0])
                self.fn[i, s] = fn
                self.fs[i, s] = fs
                self.mt[i, s] = mt
                self.mb[i, s] = mb
                fB = fn * n + fs  # on the partner
                if ti.static(self.viscous):
                    eta = self.viscosity[ai, aj]
                    if eta > 0.0 and gap > 0.0 and mode == 0:  # in contact the contact's own acts
                        fB -= paste_drag(st, i, j, arm_i, arm_j, vrel, eta, dt)
                mB = mt * n + mb
                fi -= fB
                mi += -mB - arm_i.cross(fB)
                if j >= 0:
                    st.f[j] += fB
                    st.t[j] += mB + arm_j.cross(fB)
                else:
                    self.wall_acc[-j - 1] += fB
            elif alive and gap > 0.0:
                remove = True  # a broken bond is forgotten once its pieces separate
            if remove:
                last = self.n_used[i] - 1
                self.partner[i, s] = self.partner[i, last]
                self.status[i, s] = self.status[i, last]
                self.fn[i, s] = self.fn[i, last]
                self.fs[i, s] = self.fs[i, last]
                self.mt[i, s] = self.mt[i, last]
                self.mb[i, s] = self.mb[i, last]
                if ti.static(self.maturing):
                    self.grown[i, s] = self.grown[i, last]
                self.n_used[i] = last
            else:
                s += 1
        return fi, mi

    @ti.func
    def _grow(self, i, s, ai, aj, dt):
        """Age slot s of owner i by dt; its share of strength, 1 for a pair that does not mature."""
        g = 1.0
        T = self.mature_s[ai, aj]
        if T > 0.0:
            g = self.grown[i, s]
            if g < 1.0:
                g = ti.min(1.0, g + dt / T)
                self.grown[i, s] = g
        return g

    @ti.func
    def _arm_gap(self, gap, ai, aj):
        """The gap the moment arm spans: a bounded bond's ends at the contact point."""
        out = gap
        if self.arm_at_contact[ai, aj] != 0:
            out = ti.min(gap, 0.0)
        return out

    @ti.func
    def add_stiffness(self, i, ksum: ti.template()):
        """Add the normal stiffness k̄n Ā [N/m] of owner i's intact bonds to ``ksum`` of both
        pieces (the host's stability check, ``checks.py``)."""
        st = self.state
        for b in range(self.n_used[i]):
            j = self.partner[i, b]
            if self.status[i, b] == INTACT:
                aj = 0
                rmin = st.r[i]
                if j >= 0:
                    aj = st.mat[j]
                    rmin = ti.min(rmin, st.r[j])
                else:
                    aj = self.walls.mat[-j - 1]
                rbar = self.lam[st.mat[i], aj] * rmin
                kb = self.kn[st.mat[i], aj] * 3.141592653589793 * rbar * rbar
                ksum[i] += kb
                if j >= 0:
                    ksum[j] += kb
