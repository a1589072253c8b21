"""Linear parallel bond (Potyondy & Cundall 2004; PFC ``linearpbond``), docs/physics.md §2.

A bond acts in parallel with the linear model while intact.  Conventions (piece A, piece B,
unit normal n from A to B; B may be a wall):

* Geometry: R̄ = λ̄ min(R_A, R_B) (ball-wall: λ̄ R_ball); Ā = π R̄², Ī = π R̄⁴/4, J̄ = π R̄⁴/2.
* Stiffness k̄n, k̄s [Pa/m] (stress per displacement).
* Each step, from B's motion relative to A at the contact point over dt
  (dδ_n = v_rel·n dt > 0 opening; dδ_s its tangential part; dθ_t = ω_rel·n dt twist;
  dθ_b = tangential part of ω_rel dt, bending):

      F̄_n <- F̄_n - k̄n Ā dδ_n                (compression positive)
      F̄_s <- rotate(F̄_s) - k̄s Ā dδ_s        (force on B)
      M̄_t <- M̄_t - k̄s J̄ dθ_t                (moment on B about n)
      M̄_b <- rotate(M̄_b) - k̄n Ī dθ_b        (moment on B, in plane)

  Force on B: F̄_n n + F̄_s; moment on B: M̄_t n + M̄_b; A gets the opposite.
* Peak stresses (tension positive), β̄ the moment contribution factor:
  σ̄ = -F̄_n/Ā + β̄ |M̄_b| R̄/Ī,   τ̄ = |F̄_s|/Ā + β̄ |M̄_t| R̄/J̄.
* Strength: breaks in tension if σ̄ >= σ̄_c (``pb_ten``); otherwise in shear if
  τ̄ >= τ̄_c = c̄ - σ tan φ̄, σ = -F̄_n/Ā capped at σ̄_c (``pb_coh`` = c̄, ``pb_fa`` = φ̄).
* Yield (an option, ``ParallelBond.yields``; not in Potyondy & Cundall): a bond that yields does
  not break at its strength but holds there, perfectly plastic, as a Bingham paste flows at its
  yield stress without parting.  After the update, if σ̄ > σ̄_c the parts that pull (the tension
  -F̄_n/Ā when F̄_n < 0, and the bending β̄|M̄_b|R̄/Ī) are scaled by k so that σ̄ = σ̄_c:
  k = (σ̄_c + c)/(t + b), with t, b those parts and c = max(F̄_n/Ā, 0) the compression; then if
  τ̄ > τ̄_c = max(c̄ - min(-F̄_n/Ā, σ̄_c) tan φ̄, 0), F̄_s and M̄_t are scaled by τ̄_c/τ̄.  The
  moments are also held at their own limits, |M̄_b| <= σ̄_c Ī/R̄ and |M̄_t| <= c̄ J̄/R̄ (the
  moments at which the section's edge reaches the strength), so a bond with β̄ = 0, whose
  moments do not enter σ̄ and τ̄, does not carry an unbounded moment either.  The
  stretch beyond the elastic one is kept (the force is held, not the displacement), so the
  work done past yield is dissipated.  Such a bond breaks only at its maximum gap.
* Hinge (an option, ``ParallelBond.hinge``; not in Potyondy & Cundall): M̄_t = M̄_b = 0 after
  every update, so the bond transmits its normal and shear forces only and the pieces turn
  about each other freely, as about a pin at the bond's centre: a liquid or paste bridge
  wets both surfaces and does not resist their rolling on each other (Willett et al. 2000,
  Lian et al. 1993, take a liquid bridge's force along the line of centres).  The peak stresses
  then hold no moment terms whatever β̄ is.
"""

import math

import taichi as ti

from .linear import rotate_into_plane

INTACT = 1
BROKEN_TENSION = 2
BROKEN_SHEAR = 3
BROKEN_GAP = 4  # a bounded bond whose surfaces parted beyond its maximum gap (contact/bonds.py)


@ti.func
def bond_geometry(rbar):
    """Cross-section area Ā [m²], moment of inertia Ī [m⁴] and polar moment J̄ [m⁴]."""
    r2 = rbar * rbar
    area = math.pi * r2
    inertia = 0.25 * math.pi * r2 * r2
    return area, inertia, 2.0 * inertia


@ti.func
def bond_update(n, vrel, wrel, dt, fn, fs, mt, mb, kn_b, ks_b, area, inertia, polar):
    """Incremental update of the bond's force and moments (see module docstring)."""
    vn = vrel.dot(n)
    wn = wrel.dot(n)
    fn_new = fn - kn_b * area * vn * dt
    fs_new = rotate_into_plane(fs, n) - ks_b * area * (vrel - vn * n) * dt
    mt_new = mt - ks_b * polar * wn * dt
    mb_new = rotate_into_plane(mb, n) - kn_b * inertia * (wrel - wn * n) * dt
    return fn_new, fs_new, mt_new, mb_new


@ti.func
def bond_stresses(fn, fs, mt, mb, rbar, area, inertia, polar, mcf):
    """Peak normal (tension positive) and shear stress of the bond [Pa]."""
    sigma = -fn / area + mcf * mb.norm() * rbar / inertia
    tau = fs.norm() / area + mcf * ti.abs(mt) * rbar / polar
    return sigma, tau


@ti.func
def bond_failure(sigma, tau, fn, area, ten, coh, tan_phi):
    """0 if the bond holds, BROKEN_TENSION or BROKEN_SHEAR if it breaks."""
    mode = 0
    if sigma >= ten:
        mode = BROKEN_TENSION
    else:
        s = ti.min(-fn / area, ten)
        if tau >= coh - s * tan_phi:
            mode = BROKEN_SHEAR
    return mode


@ti.func
def bond_yield(fn, fs, mt, mb, rbar, area, inertia, polar, mcf, ten, coh, tan_phi):
    """Hold a yielding bond's force and moments on its strength envelope (module docstring)."""
    pull = ti.max(-fn / area, 0.0)
    press = ti.max(fn / area, 0.0)
    bend = mcf * mb.norm() * rbar / inertia
    if pull + bend - press > ten:
        k = (ten + press) / (pull + bend)
        if fn < 0.0:
            fn = fn * k
        mb = mb * k
    s = ti.min(-fn / area, ten)
    tau_c = ti.max(coh - s * tan_phi, 0.0)
    tau = fs.norm() / area + mcf * ti.abs(mt) * rbar / polar
    if tau > tau_c:
        k = tau_c / tau
        fs = fs * k
        mt = mt * k
    mb_c = ten * inertia / rbar
    mb_n = mb.norm()
    if mb_n > mb_c:
        mb = mb * (mb_c / mb_n)
    mt_c = coh * polar / rbar
    if ti.abs(mt) > mt_c:
        mt = mt * (mt_c / ti.abs(mt))
    return fn, fs, mt, mb
