"""The contact loops, written once: an owner particle's particle-particle contacts (from the
Verlet lists) and its particle-wall contacts.

For each active contact (gap < 0) the loops compute the geometry (normal n from the owner to
the partner, gap, the moment arms to the contact point at the middle of the overlap, the
relative surface velocity), the stiffness (``contact/linear.py`` ``stiffness``) and the linear
law (``linear_force_from``; the normal spring linear, or plastic where the pair's
``plastic_ratio`` > 1 and the plastic spring is compiled in), keep the shear history (per
Verlet slot, per wall) and the plastic overlap, form a bond where the pair forms bonds on
contact (``contact/bonds.py``), and add every contact term of ``terms``
(``contact/__init__.py`` ``TERMS``; rolling resistance).  The partner's share goes in by
atomic add (a wall's into ``wall_acc``).  A contact that has separated forgets its shear
history and its plastic overlap.
"""

import taichi as ti

from .linear import linear_force, linear_force_from, stiffness
from .plastic import plastic_spring
from .sleep import wake_on_touch


@ti.data_oriented
class ContactLoops:
    """Contact loops of one simulation.

    Args:
        state, walls, tables: the particles, the walls, the pair tables (``tables.py``).
        wall_acc: the walls' force accumulators ((walls, 3) field).
        bonds: the bond store, or None (bonds compiled out).
        terms: the contact terms compiled in (each with ``pair`` and ``wall``, ``contact/rolling.py``).
        max_walls: wall slots (the shear history has one per particle and wall).
        plastic: the plastic normal spring compiled in (``plastic.py``; a pair uses it where its
            ``plastic_ratio`` > 1); its plastic overlap is kept per Verlet slot (``histp`` of
            the neighbour search) and per particle and wall (``histp_w``).

        wake_speed: sleeping compiled in (``sleep.py``): the wake speed's 0-d field [m/s], or
            None (no sleeping).  A pair of two sleepers is skipped.

    The neighbour lists are set with :meth:`attach` before the first step.
    """

    def __init__(
        self,
        state,
        walls,
        tables,
        wall_acc,
        bonds,
        terms,
        capacity: int,
        max_walls: int,
        real,
        plastic: bool = False,
        wake_speed=None,
    ) -> None:
        self.state = state
        self.walls = walls
        self.tables = tables
        self.wall_acc = wall_acc
        self.bonds = bonds
        self.has_bonds = bonds is not None
        self.terms = list(terms)
        self.hist_w = ti.Vector.field(3, real, (capacity, max(max_walls, 1)))  # shear history with each wall
        self.plastic = bool(plastic)
        self.histp_w = ti.field(real, (capacity, max(max_walls, 1))) if self.plastic else None
        self.sleep = wake_speed is not None
        self.wake_speed = wake_speed
        self.nbr = None

    def attach(self, nbr) -> None:
        """The Verlet lists the particle-particle loop reads (``neighbor/grid.py``)."""
        self.nbr = nbr

    @ti.func
    def particle_forces(self, i, dt):
        """Force and torque on owner i from its particle-particle contacts."""
        st = self.state
        tb = self.tables
        nbr = self.nbr
        fi = ti.Vector([0.0, 0.0, 0.0])
        ti_ = ti.Vector([0.0, 0.0, 0.0])
        xi = st.x[i]
        ri = st.r[i]
        mi = st.m[i]
        ai = st.mat[i]
        for k in range(nbr.nbr_n[i]):
            j = nbr.nbr[i, k]
            if ti.static(self.sleep):  # two sleepers: nothing moves, nothing changes
                if st.asleep[i] != 0 and st.asleep[j] != 0:
                    continue
            dx = st.x[j] - xi
            rsum = ri + st.r[j]
            d2 = dx.norm_sqr()
            if st.active[j] != 0 and d2 < rsum * rsum and d2 > 0.0:
                d = ti.sqrt(d2)
                gap = d - rsum
                n = dx / d
                arm_i = (ri + 0.5 * gap) * n
                arm_j = arm_i - dx
                vrel = (st.v[j] + st.w[j].cross(arm_j)) - (st.v[i] + st.w[i].cross(arm_i))
                if ti.static(self.sleep):
                    wake_on_touch(st, i, j, vrel, self.wake_speed[None])
                mj = st.m[j]
                aj = st.mat[j]
                kn, ks = stiffness(
                    tb.kn[ai, aj], tb.ks[ai, aj], tb.emod[ai, aj], tb.kratio[ai, aj], ri, st.r[j], False
                )
                F = ti.Vector([0.0, 0.0, 0.0])
                fs = ti.Vector([0.0, 0.0, 0.0])
                if ti.static(self.plastic):
                    fn_l, nbr.histp[i, k], beta_n = plastic_spring(
                        gap, nbr.histp[i, k], kn, tb.beta[ai, aj], tb.plastic_ratio[ai, aj]
                    )
                    F, fs, _ = linear_force_from(
                        fn_l,
                        n,
                        vrel,
                        nbr.hist[i, k],
                        kn,
                        ks,
                        tb.mu[ai, aj],
                        beta_n,
                        tb.beta_s[ai, aj],
                        tb.dp_no_tension[ai, aj],
                        mi * mj / (mi + mj),
                        dt,
                    )
                else:
                    F, fs, _ = linear_force(
                        gap,
                        n,
                        vrel,
                        nbr.hist[i, k],
                        kn,
                        ks,
                        tb.mu[ai, aj],
                        tb.beta[ai, aj],
                        tb.beta_s[ai, aj],
                        tb.dp_no_tension[ai, aj],
                        mi * mj / (mi + mj),
                        dt,
                    )
                nbr.hist[i, k] = fs
                if ti.static(self.has_bonds):
                    self.bonds.on_contact(i, j, ai, aj, gap, ti.min(ri, st.r[j]))
                fi += F
                st.f[j] -= F
                ft = F - F.dot(n) * n
                if ft.norm_sqr() > 0.0:  # a purely normal force has no moment about centres
                    ti_ += arm_i.cross(F)
                    st.t[j] -= arm_j.cross(F)
                for term in ti.static(self.terms):
                    fi, ti_ = term.pair(i, j, ri, ai, aj, n, gap, kn, dt, fi, ti_)
            elif nbr.hist[i, k].norm_sqr() > 0.0:
                # contact lost: forget its shear history (written only when there is one)
                nbr.hist[i, k] = ti.Vector([0.0, 0.0, 0.0])
            if ti.static(self.plastic):  # and its plastic overlap
                if not (st.active[j] != 0 and d2 < rsum * rsum and d2 > 0.0) and nbr.histp[i, k] != 0.0:
                    nbr.histp[i, k] = 0.0
        return fi, ti_

    @ti.func
    def wall_forces(self, i, dt):
        """Force and torque on particle i from its contacts with the walls."""
        st = self.state
        tb = self.tables
        walls = self.walls
        fi = ti.Vector([0.0, 0.0, 0.0])
        ti_ = ti.Vector([0.0, 0.0, 0.0])
        for w in range(walls.count[None]):
            # quick reject (a plane's front, a cone's ends) before the general surface query
            if walls.out_of_reach(w, st.x[i], st.r[i]):
                if self.hist_w[i, w].norm_sqr() > 0.0:
                    self.hist_w[i, w] = ti.Vector([0.0, 0.0, 0.0])
                if ti.static(self.plastic):
                    self.histp_w[i, w] = 0.0
                continue
            sd, n, q = walls.surface(w, st.x[i])
            gap = sd - st.r[i]
            if walls.reaches(sd, st.r[i]):
                ai = st.mat[i]
                aw = walls.mat[w]
                arm = (st.r[i] + 0.5 * gap) * n
                vrel = walls.vel[w] - (st.v[i] + st.w[i].cross(arm))
                kn, ks = stiffness(
                    tb.kn[ai, aw], tb.ks[ai, aw], tb.emod[ai, aw], tb.kratio[ai, aw], st.r[i], st.r[i], True
                )
                F = ti.Vector([0.0, 0.0, 0.0])
                fs = ti.Vector([0.0, 0.0, 0.0])
                if ti.static(self.plastic):
                    fn_l, self.histp_w[i, w], beta_n = plastic_spring(
                        gap, self.histp_w[i, w], kn, tb.beta[ai, aw], tb.plastic_ratio[ai, aw]
                    )
                    F, fs, _ = linear_force_from(
                        fn_l,
                        n,
                        vrel,
                        self.hist_w[i, w],
                        kn,
                        ks,
                        tb.mu[ai, aw],
                        beta_n,
                        tb.beta_s[ai, aw],
                        tb.dp_no_tension[ai, aw],
                        st.m[i],
                        dt,
                    )
                else:
                    F, fs, _ = linear_force(
                        gap,
                        n,
                        vrel,
                        self.hist_w[i, w],
                        kn,
                        ks,
                        tb.mu[ai, aw],
                        tb.beta[ai, aw],
                        tb.beta_s[ai, aw],
                        tb.dp_no_tension[ai, aw],
                        st.m[i],
                        dt,
                    )
                self.hist_w[i, w] = fs
                if ti.static(self.has_bonds):
                    self.bonds.on_contact(i, -(w + 1), ai, aw, gap, st.r[i])
                fi += F
                ti_ += arm.cross(F)
                self.wall_acc[w] -= F
                for term in ti.static(self.terms):
                    fi, ti_ = term.wall(i, w, ai, aw, n, gap, kn, dt, fi, ti_)
            else:
                if self.hist_w[i, w].norm_sqr() > 0.0:
                    self.hist_w[i, w] = ti.Vector([0.0, 0.0, 0.0])
                if ti.static(self.plastic):
                    self.histp_w[i, w] = 0.0
        return fi, ti_
