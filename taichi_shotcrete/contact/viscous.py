"""Paste viscosity: a viscous drag on the relative motion of two pieces in contact through paste.

Fresh concrete is a Bingham fluid: what it takes from a stone that ploughs into it is lost to
its plastic viscosity, not stored in springs.  The linear law's dashpot damps only the normal
overlap rate, and only while the pair is loaded; a stone turned sideways in a bed of mortar
balls slides through it as through wet sand.  This term adds, on every contact of a pair whose
``viscosity`` eta [Pa s] is > 0, a Stokes drag on the whole relative velocity of the surfaces
at the contact point (normal and tangential):

    F_A = c vrel,   c = 3 pi eta d*,   d* = 2 R_A R_B / (R_A + R_B)  (ball-wall: d* = 2 R_ball)

with vrel the velocity of B's surface relative to A's (``pairs.py``), applied at the contact
point, so it also acts on the spins (torque arm x F) and conserves linear and angular
momentum.  d* is the Stokes diameter of the pair's effective sphere (the same R_eff as the
rolling term's); a sphere of diameter d moving at u through a Newtonian fluid of viscosity
eta feels 3 pi eta d u (Stokes 1851).  The drag of a stone embedded in paste is the sum over
its contacts; the pair form makes it exchange momentum only with the paste it touches, as a
continuum drag would with the paste around it.

Source of the numbers: wet-mix shotcrete's plastic viscosity is of the order of 10-100 Pa s
(Beaupré 1994, PhD thesis, University of British Columbia; Jolin, Burns, Bissonnette et al.
measure the same order on pumped shotcrete mixes), which stops a 15 mm stone at 20 m/s within
a few centimetres of paste and a 5 mm stone within a few millimetres: stopping length
m u / c grows as d^2 (``docs/physics.md`` §1c).

Cap: the drag alone changes the relative surface velocity by c dt K in one step, with K =
1/m_A + 1/m_B + |arm_A|^2/I_A + |arm_B|^2/I_B (ball-wall: 1/m + |arm|^2/I) the inverse mass of
the contact point's tangential motion, the larger one (the normal direction's lacks the spin
terms); c is limited to 1/(dt K), so the term brings the relative velocity to zero within a
step at most and never reverses it (explicit stability, as the rolling term's cap).

Closed form (two spheres in contact, no spring in shear, no friction): the relative tangential
surface velocity decays as exp(-c K t); checked in ``tests/unit/test_viscous.py``.

Across a bond.  The paste does not stop at the contact: two pieces joined by a paste bridge
(an intact parallel bond whose ``ParallelBond.viscosity`` is > 0) feel the same drag while
they are apart, on the relative velocity of the bond's ends (``paste_drag`` with the bond's
arms, called from the bond loop).  With a yielding bond the pair is a Bingham element: a pull
above the bond's strength F_y opens it at the rate (F - F_y) / c, not at once.  The closed form
(two spheres apart, bond at no force, moving apart along the line of centres: the opening rate
decays as exp(-c (1/m_A + 1/m_B) t)) is checked in ``tests/unit/test_bond_viscosity.py``.
"""

import taichi as ti


@ti.func
def viscous_coefficient(eta, d_star, k_inv, dt):
    """c [N s/m] = 3 pi eta d*, capped at 1 / (dt K) (module docstring)."""
    c = 3.0 * 3.141592653589793 * eta * d_star
    return ti.min(c, 1.0 / (dt * k_inv))


@ti.func
def paste_drag(st, i, j, arm_i, arm_j, vrel, eta, dt):
    """The drag [N] on particle i of its link through paste (a contact, or a bond while apart)
    to j (a particle, or a wall when j < 0), the link's point at ``arm_i`` from i and ``arm_j``
    from j, moving at ``vrel`` relative to i's surface there; j takes minus it."""
    ri = st.r[i]
    d_star = 2.0 * ri
    k_inv = 1.0 / st.m[i] + arm_i.norm_sqr() / st.inertia[i]
    if j >= 0:
        rj = st.r[j]
        d_star = 2.0 * ri * rj / (ri + rj)
        k_inv += 1.0 / st.m[j] + arm_j.norm_sqr() / st.inertia[j]
    return viscous_coefficient(eta, d_star, k_inv, dt) * vrel


@ti.data_oriented
class PasteViscosity:
    """The paste-viscosity contact term (module docstring; the contact-term protocol is
    ``rolling.py``'s)."""

    def __init__(self, state, tables, wall_acc, walls=None) -> None:
        self.state = state
        self.tables = tables
        self.wall_acc = wall_acc
        self.walls = walls  # the walls' velocities (a moving wall drags the paste along)

    @staticmethod
    def needed(materials) -> bool:
        """Does a pair of the material table have a paste viscosity?"""
        return materials.any_pair(lambda p: p.viscosity > 0)

    @ti.func
    def pair(self, i, j, ri, ai, aj, n, gap, kn, dt, fi, ti_):
        """Particle i (radius ri) in contact with particle j (``rolling.py``'s arguments)."""
        st = self.state
        eta = self.tables.viscosity[ai, aj]
        if eta > 0.0:
            rj = st.r[j]
            arm_i = (ri + 0.5 * gap) * n
            arm_j = arm_i - (ri + rj + gap) * n
            vrel = (st.v[j] + st.w[j].cross(arm_j)) - (st.v[i] + st.w[i].cross(arm_i))
            F = paste_drag(st, i, j, arm_i, arm_j, vrel, eta, dt)
            fi += F
            ti_ += arm_i.cross(F)
            st.f[j] -= F
            st.t[j] -= arm_j.cross(F)
        return fi, ti_

    @ti.func
    def wall(self, i, w, ai, aw, n, gap, kn, dt, fi, ti_):
        """Particle i's contact with wall w (the wall as piece B, infinitely heavy)."""
        st = self.state
        eta = self.tables.viscosity[ai, aw]
        if eta > 0.0:
            ri = st.r[i]
            arm = (ri + 0.5 * gap) * n
            vrel = self.walls.vel[w] - (st.v[i] + st.w[i].cross(arm))
            F = paste_drag(st, i, -(w + 1), arm, arm, vrel, eta, dt)
            fi += F
            ti_ += arm.cross(F)
            self.wall_acc[w] -= F
        return fi, ti_
