"""PFC ``linear`` contact model: linear springs, Coulomb slider and dashpots.

Source: Itasca PFC3D 5 "Linear Model" (the model of Table 6's aggregate-aggregate and
aggregate-wall contacts); written out in ``docs/physics.md`` §1.

Conventions (one contact between piece A and piece B):

* ``n`` is the unit normal from A to B; ``gap`` g = d - (R_A + R_B) [m] (ball-wall: distance
  to the surface minus R); the contact is active when g <= 0.
* ``vrel`` [m/s] is the velocity of B's surface relative to A's surface at the contact point
  (omega x r terms included).
* Normal force magnitude, compression positive:
  ``F_n = kn (-g) - c_n (vrel . n)``, with the linear part ``kn (-g) >= 0``.
  ``c = 2 beta sqrt(m_c k)``, m_c = m_A m_B / (m_A + m_B) (ball-wall: m_c = m_ball).
  With ``dp_no_tension`` (PFC dashpot mode 1) the total is clipped at zero.
* Shear force: incremental.  The stored linear shear force (force on A) is first rotated
  into the current tangent plane (projected and rescaled to keep its magnitude), then
  ``F_s <- F_s + ks dδ_s`` with dδ_s = vrel_t dt; if |F_s| > mu F_n^l it is scaled back to
  mu F_n^l (sliding), and the shear dashpot ``c_s vrel_t`` acts only while not sliding.
* Force on A: ``-F_n n + F_s (+ dashpot)``; force on B is its negative.
"""

import taichi as ti


@ti.func
def rotate_into_plane(fs, n):
    """Project a stored shear vector onto the plane normal to ``n``, keeping its length."""
    out = fs
    m0 = fs.norm_sqr()
    if m0 > 0.0:
        out = fs - fs.dot(n) * n
        m1 = out.norm_sqr()
        if m1 > 0.0:
            out *= ti.sqrt(m0 / m1)
    return out


@ti.func
def stiffness(kn_direct, ks_direct, emod, kratio, r_a, r_b, is_wall: ti.template()):
    """Normal and shear stiffness [N/m]: given directly, or from the modulus E* [Pa].

    Deformability method: kn = pi r^2 E* / L, r = min(R_A, R_B), L = R_A + R_B; for a wall
    r = L = R.  ks = kn / kratio.
    """
    kn = kn_direct
    ks = ks_direct
    if emod > 0.0:
        r = r_a
        big_l = r_a
        if ti.static(not is_wall):
            r = ti.min(r_a, r_b)
            big_l = r_a + r_b
        kn = 3.141592653589793 * r * r * emod / big_l
        ks = kn / kratio
    return kn, ks


@ti.func
def linear_force(gap, n, vrel, fs_old, kn, ks, mu, beta_n, beta_s, no_tension, m_c, dt):
    """The linear model for one active contact (gap <= 0): :func:`linear_force_from` with the
    linear spring's normal force kn (-gap)."""
    return linear_force_from(kn * (-gap), n, vrel, fs_old, kn, ks, mu, beta_n, beta_s, no_tension, m_c, dt)


@ti.func
def linear_force_from(fn_lin, n, vrel, fs_old, kn, ks, mu, beta_n, beta_s, no_tension, m_c, dt):
    """Evaluate the linear model for one active contact whose spring gives ``fn_lin`` [N] >= 0
    (kn (-gap) for the linear spring; ``plastic.py`` for the plastic one).

    Args:
        fn_lin: the normal spring's force [N] (compression positive).
        n: unit normal from A to B.
        vrel: velocity of B relative to A at the contact point [m/s].
        fs_old: stored linear shear force on A from the previous step [N].
        kn, ks: stiffnesses [N/m]; mu: friction [-]; beta_n, beta_s: damping ratios [-].
        no_tension: 1 to clip the total normal force at zero (dashpot mode 1).
        m_c: contact mass [kg]; dt: time step [s].

    Returns:
        (force on A [N], new stored shear force [N], normal force magnitude [N]).
    """
    vn = vrel.dot(n)
    vt = vrel - vn * n
    fn = fn_lin
    if beta_n > 0.0:
        fn -= 2.0 * beta_n * ti.sqrt(m_c * kn) * vn
    if no_tension != 0 and fn < 0.0:
        fn = 0.0
    fs = rotate_into_plane(fs_old, n) + ks * dt * vt
    fs_lim = mu * fn_lin
    fs_mag2 = fs.norm_sqr()
    fs_total = fs
    if fs_mag2 > fs_lim * fs_lim:
        fs *= fs_lim / ti.sqrt(fs_mag2)
        fs_total = fs
    elif beta_s > 0.0:
        fs_total = fs + 2.0 * beta_s * ti.sqrt(m_c * ks) * vt
    return -fn * n + fs_total, fs, fn
