"""Time integration and PFC local damping.

Central-difference (leapfrog) scheme as in PFC: velocities live at half steps,
    v(t + dt/2) = v(t - dt/2) + F_d(t) / m dt,     x(t + dt) = x(t) + v(t + dt/2) dt,
and the same for spheres' rotation, omega += M_d / I dt (I = 2/5 m R^2).

Local damping (PFC ``damp``, PHYSICS.md §3), per degree of freedom on the unbalanced force:
    F_d,i = F_i - alpha |F_i| sign(v_i)
with alpha the material's ``local_damping`` (Table 4: 0.7).  It is a quasi-static device: in
free flight under gravity it changes the effective acceleration to (1 - alpha) g falling and
(1 + alpha) g rising.
"""


import taichi as ti


@ti.func
def sign0(a):
    """sign(a) with sign(0) = 0."""
    s = 0.0
    if a > 0.0:
        s = 1.0
    elif a < 0.0:
        s = -1.0
    return s


@ti.func
def local_damping(force, vel, alpha):
    """PFC local damping of a force (or moment) vector against a velocity (or spin)."""
    out = force
    if alpha > 0.0:
        for c in ti.static(range(3)):
            out[c] = force[c] - alpha * ti.abs(force[c]) * sign0(vel[c])
    return out
