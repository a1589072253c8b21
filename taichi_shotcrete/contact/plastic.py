"""Walton-Braun plastic normal spring: a contact that loads soft and unloads stiff.

Source: O. R. Walton and R. L. Braun (1986), "Viscosity, granular-temperature, and stress
calculations for shearing assemblies of inelastic, frictional disks", J. Rheol. 30, 949; the
same law without its adhesive branch in S. Luding (2008), "Cohesive, frictional powders:
contact models for tension", Granular Matter 10, 235 (eq. 2).  Written out in
``docs/physics.md`` §1.

For an overlap δ = -gap >= 0, with loading stiffness k1 (the pair's ``kn``) and unloading
stiffness k2 = r k1 (r = ``plastic_ratio`` >= 1) and the plastic overlap δ0 kept per contact:

    F_n^l = k1 δ                   on the loading branch, while k1 δ <= k2 (δ - δ0); there
                                   δ0 = δ (1 - 1/r): the largest overlap so far sets it;
    F_n^l = max(0, k2 (δ - δ0))    unloading and reloading below that largest overlap.

A contact pressed to δ_max and released gives back k2 (δ_max - δ0)^2 / 2 = k1 δ_max^2 / (2 r)
of the k1 δ_max^2 / 2 it took: the coefficient of restitution of a head-on impact without
dashpot is e = 1 / sqrt(r), whatever the mass and speed, and the pieces part with their
surfaces still overlapping by δ0 = δ_max (1 - 1/r) (a fresh paste keeps the dent).  r = 1 is
the linear spring (δ0 = 0).  The dashpot and the Coulomb slider of ``linear.py`` act on top,
with F_n^l in place of kn δ; inside the dent (0 < δ < δ0, F_n^l = 0) the surfaces have parted
and neither acts (:func:`plastic_spring`, which both contact loops of ``pairs.py`` call).  The
stiff branch sets the time step: the critical estimate uses k2 (``checks.critical_dt``).
"""

import taichi as ti


@ti.func
def plastic_normal(overlap, delta0, k1, ratio):
    """(F_n^l [N], the new plastic overlap δ0 [m]) for overlap δ [m] >= 0 (module docstring)."""
    f_load = k1 * overlap
    f_unload = k1 * ratio * (overlap - delta0)
    fn = f_unload
    d0 = delta0
    if f_load <= f_unload:  # on the loading branch: the largest overlap so far
        fn = f_load
        d0 = overlap * (1.0 - 1.0 / ratio)
    if fn < 0.0:
        fn = 0.0
    return fn, d0


@ti.func
def plastic_spring(gap, delta0, kn, beta_n, ratio):
    """One contact's normal spring as the contact loops use it: (F_n^l [N], the new plastic
    overlap [m], the normal damping ratio that acts).  ``ratio`` <= 1: the linear spring
    kn (-gap), the overlap and ``beta_n`` as they are; otherwise :func:`plastic_normal`, with
    no dashpot inside the dent (F_n^l = 0: the surfaces have parted)."""
    fn = kn * (-gap)
    d0 = delta0
    beta = beta_n
    if ratio > 1.0:
        fn, d0 = plastic_normal(-gap, delta0, kn, ratio)
        if fn <= 0.0:
            beta = 0.0
    return fn, d0, beta
