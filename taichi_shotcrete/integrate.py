"""Time integration and PFC local damping.

Central-difference (leapfrog) scheme as in PFC: velocities live at half steps,
    v(t + dt/2) = v(t - dt/2) + F_d(t) / m dt,     x(t + dt) = x(t) + v(t + dt/2) dt,
and the same for spheres' rotation, omega += M_d / I dt (I = 2/5 m R^2).

Local damping (PFC ``damp``, docs/physics.md §3), per degree of freedom on the unbalanced force:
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


@ti.func
def advance(sim: ti.template(), i):
    """One step of slot i of ``sim`` (a :class:`~taichi_shotcrete.simulation.Simulation`): the
    forces of this step are complete.

    For i below the number of walls, the wall's accumulated force is published
    (``wall_force``) and the wall moves with its velocity.  An active particle that is not
    fixed gets the damped force and torque (its material's local damping, or its own
    ``alpha_p`` >= 0), then moves; one that has left the domain box is removed and counted
    with its mass; one that has travelled more than half the skin from its position at the
    last list build, relative to the lists' common drift (``neighbor/grid.py``), asks for a
    rebuild.  Force and torque are cleared for the next step (with ``keep_force`` compiled in,
    the force is first kept in ``f_last``: the particle's unbalanced force of this step).
    """
    st = sim.state
    dt = sim.dt[None]
    lo = sim.lo[None]
    hi = sim.hi[None]
    half = 0.5 * sim.nbr.skin[None]
    nw = sim.walls.count[None]
    if i < nw:
        sim.wall_force[i] = sim.wall_acc[i]
        sim.wall_acc[i] = ti.Vector([0.0, 0.0, 0.0])
        sim.walls.translate(i, dt)
    if i < st.n_used[None] and st.active[i] != 0:
        if ti.static(sim.sleep):
            if st.asleep[i] == 0:  # a sleeper stays where it is, at rest (simulation.py ``sleep``)
                move(sim, i, dt, lo, hi, half)
        else:
            move(sim, i, dt, lo, hi, half)
    if i < st.n_used[None]:
        if ti.static(sim.keep_force):  # kept for the sleep rule's balance test (a sleeper's is partial)
            st.f_last[i] = st.f[i]
        st.f[i] = ti.Vector([0.0, 0.0, 0.0])
        st.t[i] = ti.Vector([0.0, 0.0, 0.0])


@ti.func
def move(sim: ti.template(), i, dt, lo, hi, half):
    """Active particle i: damped force and torque into velocities, then the new position;
    removed when outside the domain box, a list rebuild asked for past half the skin."""
    st = sim.state
    if st.fixed[i] == 0:
        alpha = sim.tables.local_damping[st.mat[i]]
        if st.alpha_p[i] >= 0.0:  # a per-particle value (the scene's deposit damping)
            alpha = st.alpha_p[i]
        F = local_damping(st.f[i], st.v[i], alpha)
        T = local_damping(st.t[i], st.w[i], alpha)
        st.v[i] += F / st.m[i] * dt
        st.w[i] += T / st.inertia[i] * dt
    st.x[i] += st.v[i] * dt
    p = st.x[i]
    if (p < lo).any() or (p > hi).any():
        st.active[i] = 0
        sim.removed_n[None] += 1
        sim.removed_m[None] += st.m[i]
    else:
        # travel relative to the common drift since the build; tau counts the time since
        # the build up to the start of this step
        ref = sim.nbr.x_build[i] + sim.nbr.drift[None] * (sim.nbr.tau[None] + dt)
        if (p - ref).norm_sqr() > half * half:
            sim.rebuild[None] = 1
