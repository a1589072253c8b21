"""Verification cases of the linear contact law and the walls: restitution and contact duration
(particle-particle and particle-wall), the plastic spring's restitution and dent, reflection
from a tilted plane and inside a cone, momentum and energy of a cloud, rolling to 5/7 of the
initial speed, the Coulomb limit."""

from __future__ import annotations

import math

import numpy as np

from ..materials import LinearContact
from ..walls import Cone, Plane
from .common import (
    KN,
    RHO,
    CaseResult,
    R,
    _result,
    _sim,
    _table,
    duration_closed_form,
    restitution_closed_form,
)


# ---------------------------------------------------------------- impacts
def _pair_impact(beta: float = 0.3, v0: float = 1.0, plastic_ratio: float = 1.0):
    table = _table(LinearContact(kn=KN, ks=KN * 2 / 7, mu=0.3, beta=beta, plastic_ratio=plastic_ratio))
    m = RHO * 4 / 3 * math.pi * R**3
    tc = duration_closed_form(KN, m / 2, beta)
    sim = _sim(table, dt=tc / 2000)
    gap0 = 2e-6
    sim.add_particles([[-R - gap0, 0, 0], [R + gap0, 0, 0]], R, "ball", v=[[v0 / 2, 0, 0], [-v0 / 2, 0, 0]])
    steps_in = 0
    for _ in range(8000):
        sim.step(1)
        x = sim.state.x.to_numpy()[:2]
        if np.linalg.norm(x[1] - x[0]) < 2 * R:
            steps_in += 1
        elif steps_in:
            break
    v = sim.state.v.to_numpy()[:2]
    e = -(v[1, 0] - v[0, 0]) / (-v0)
    return e, steps_in * float(sim.dt[None]), tc


def case_restitution_pp() -> CaseResult:
    beta = 0.3
    e, _, _ = _pair_impact(beta)
    return _result(
        "restitution_pp",
        e,
        restitution_closed_form(beta),
        0.01,
        "two-sphere head-on impact: coefficient of restitution vs exp(-beta pi/sqrt(1-beta^2))",
        beta=beta,
    )


def case_duration_pp() -> CaseResult:
    beta = 0.3
    _, t, tc = _pair_impact(beta)
    return _result(
        "duration_pp",
        t,
        tc,
        0.01,
        "two-sphere head-on impact: contact duration vs pi/(omega_0 sqrt(1-beta^2))",
        beta=beta,
    )


def _wall_impact(wall, x0, v0, beta=0.3, mu=0.0, steps=20000, plastic_ratio=1.0):
    """Fire one ball at a wall; returns (outgoing velocity, steps in contact, dt, the contact
    duration's closed form); the simulation is kept as ``_wall_impact.last``."""
    table = _table(LinearContact(kn=KN, ks=KN * 2 / 7, mu=mu, beta=beta, plastic_ratio=plastic_ratio))
    m = RHO * 4 / 3 * math.pi * R**3
    tc = duration_closed_form(KN, m, beta)
    sim = _sim(table, dt=tc / 2000)
    sim.add_wall(wall)
    sim.add_particles([x0], R, "ball", v=[v0])
    steps_in = 0
    for _ in range(steps):
        sim.step(1)
        f = sim.wall_forces()[0]
        if np.linalg.norm(f) > 0:
            steps_in += 1
        elif steps_in:
            break
    _wall_impact.last = sim
    return sim.state.v.to_numpy()[0], steps_in, float(sim.dt[None]), tc


def case_restitution_wall() -> CaseResult:
    beta = 0.3
    v, _, _, _ = _wall_impact(Plane((0, 0, 0), (0, 0, 1), "wall"), (0, 0, R + 2e-6), (0, 0, -1.0), beta)
    return _result(
        "restitution_wall",
        v[2] / 1.0,
        restitution_closed_form(beta),
        0.01,
        "sphere-plane normal impact: restitution vs closed form (m_c = m)",
        beta=beta,
    )


def case_duration_wall() -> CaseResult:
    beta = 0.3
    _, n_in, dt, tc = _wall_impact(Plane((0, 0, 0), (0, 0, 1), "wall"), (0, 0, R + 2e-6), (0, 0, -1.0), beta)
    return _result(
        "duration_wall",
        n_in * dt,
        tc,
        0.01,
        "sphere-plane normal impact: contact duration vs closed form (m_c = m)",
        beta=beta,
    )


PLASTIC_RATIO = 4.0  # k2 / k1 of the plastic cases: e = 1 / sqrt(4) = 0.5


def case_plastic_pp() -> CaseResult:
    """Two spheres with the plastic spring (contact/plastic.py), no dashpot, head-on."""
    e, _, _ = _pair_impact(0.0, plastic_ratio=PLASTIC_RATIO)
    return _result(
        "plastic_pp",
        e,
        1.0 / math.sqrt(PLASTIC_RATIO),
        0.01,
        "two-sphere head-on impact, Walton-Braun plastic spring k2 = 4 k1, no dashpot: restitution vs "
        "1/sqrt(k2/k1)",
        plastic_ratio=PLASTIC_RATIO,
    )


def case_plastic_wall() -> CaseResult:
    """A sphere onto a plane with the plastic spring, no dashpot; the dent it leaves."""
    v, _, _, _ = _wall_impact(
        Plane((0, 0, 0), (0, 0, 1), "wall"), (0, 0, R + 2e-6), (0, 0, -1.0), 0.0, plastic_ratio=PLASTIC_RATIO
    )
    sim = _wall_impact.last
    m = RHO * 4 / 3 * math.pi * R**3
    dmax = 1.0 * math.sqrt(m / KN)  # the largest overlap: k1 dmax^2 / 2 = m v^2 / 2
    dent = float(sim.contact_loops.histp_w.to_numpy()[0, 0])
    res = _result(
        "plastic_wall",
        v[2] / 1.0,
        1.0 / math.sqrt(PLASTIC_RATIO),
        0.01,
        "sphere-plane normal impact, plastic spring k2 = 4 k1, no dashpot: restitution vs 1/sqrt(k2/k1); "
        "the dent as it leaves vs dmax (1 - k1/k2)",
        plastic_ratio=PLASTIC_RATIO,
        dent_m=dent,
        dent_expected_m=dmax * (1 - 1 / PLASTIC_RATIO),
    )
    res.passed = res.passed and abs(dent / (dmax * (1 - 1 / PLASTIC_RATIO)) - 1) < 0.01
    return res


def _reflection_angle(v_out, n_out, t_hat) -> float:
    return math.degrees(math.atan2(float(np.dot(v_out, t_hat)), float(np.dot(v_out, n_out))))


def case_plane_tilted() -> CaseResult:
    """Oblique frictionless impact on a plane tilted by 30 deg: v_t kept, v_n -> -e v_n."""
    beta = 0.3
    th = math.radians(30)
    n = np.array([math.sin(th), 0.0, math.cos(th)])
    t = np.array([math.cos(th), 0.0, -math.sin(th)])
    v0 = -1.0 * n + 0.7 * t
    e = restitution_closed_form(beta)
    v, _, _, _ = _wall_impact(Plane((0, 0, 0), tuple(n), "wall"), tuple((R + 2e-6) * n), tuple(v0), beta)
    measured = _reflection_angle(v, n, t)
    expected = math.degrees(math.atan2(0.7, e * 1.0))
    return _result(
        "plane_tilted",
        measured,
        expected,
        0.01,
        "oblique frictionless impact on a 30 deg plane: outgoing angle from the normal [deg]",
        v_out=v.tolist(),
    )


def case_cone_inside() -> CaseResult:
    """A ball inside a converging cone moving radially outwards hits the inner surface."""
    beta = 0.3
    r0, r1, ln = 0.03, 0.02, 0.1
    cone = Cone((0, 0, 0), (1, 0, 0), r0, r1, ln, "wall")
    s = 0.5 * ln
    r_s = r0 + (r1 - r0) * s / ln
    gen = np.array([ln, r1 - r0]) / math.hypot(ln, r1 - r0)  # (s, rho) tangent
    n_out = np.array([-gen[1], gen[0]])  # inward normal in (s, rho)
    n_out = -n_out if n_out[1] > 0 else n_out  # points to the axis side (rho decreasing)
    n3 = np.array([n_out[0], n_out[1], 0.0])
    t3 = np.array([gen[0], gen[1], 0.0])
    # start just inside the surface, along the normal
    foot = np.array([s, r_s, 0.0])
    x0 = foot + (R + 2e-6) * n3
    v0 = np.array([0.0, 1.0, 0.0])
    e = restitution_closed_form(beta)
    v, _, _, _ = _wall_impact(cone, tuple(x0), tuple(v0), beta)
    measured = _reflection_angle(v, n3, t3)
    expected = math.degrees(math.atan2(float(v0 @ t3), -e * float(v0 @ n3)))
    return _result(
        "cone_inside",
        measured,
        expected,
        0.01,
        "radial frictionless impact on the inside of a 5.7 deg (half angle) cone: "
        "outgoing angle from the local normal [deg]",
        half_angle_deg=cone.half_angle_deg,
        v_out=v.tolist(),
    )


# ---------------------------------------------------------------- invariants
def _cloud(n=40, seed=3, mu=0.5, beta=0.3):
    rng = np.random.default_rng(seed)
    table = _table(LinearContact(kn=KN, ks=KN * 2 / 7, mu=mu, beta=beta, beta_s=beta))
    sim = _sim(table, domain=((-1, -1, -1), (1, 1, 1)), capacity=n, dt=2e-6)
    r = rng.uniform(2e-3, 4e-3, n)
    # a loose cubic arrangement with random jitter so many pairs collide
    side = int(math.ceil(n ** (1 / 3)))
    g = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 3)[:n]
    x = g * 7.0e-3 + rng.uniform(-1e-3, 1e-3, (n, 3))
    v = rng.normal(0, 1.0, (n, 3)) - 0.0
    v -= v.mean(0)
    w = rng.normal(0, 200.0, (n, 3))
    sim.add_particles(x, r, "ball", v=v, w=w)
    return sim


def case_momentum() -> CaseResult:
    sim = _cloud()
    p0, L0 = sim.momentum()
    s = sim.state.snapshot()
    p_scale = float((s["m"] * np.linalg.norm(s["v"], axis=1)).sum())
    L_scale = float(
        (s["m"] * np.linalg.norm(np.cross(s["x"], s["v"]), axis=1)).sum()
        + (s["inertia"] * np.linalg.norm(s["w"], axis=1)).sum()
    )
    seen = 0
    for _ in range(30):
        sim.step(100)
        seen += sim.contacts()[0]
    p1, L1 = sim.momentum()
    err = max(np.linalg.norm(p1 - p0) / p_scale, np.linalg.norm(L1 - L0) / L_scale)
    return _result(
        "momentum",
        err,
        0.0,
        1e-9,
        "40 spinning spheres colliding with friction and dashpots, no walls/gravity/local "
        "damping: relative change of total linear and angular momentum (f64)",
        relative=False,
        neighbour_builds=sim.nbr.builds,
        contacts_sampled=seen,
    )


def case_energy() -> CaseResult:
    """Oblique collision of two spinning spheres, no damping, sticking friction."""
    table = _table(LinearContact(kn=KN, ks=KN * 2 / 7, mu=10.0, beta=0.0))
    sim = _sim(table, dt=5e-8)
    dx = 0.5 * math.sqrt((2 * R) ** 2 - (1.2 * R) ** 2) + 1e-6
    sim.add_particles(
        [[-dx, -0.6 * R, 0], [dx, 0.6 * R, 0]],
        R,
        "ball",
        v=[[0.5, 0, 0], [-0.5, 0, 0]],
        w=[[0, 0, 100.0], [0, 50.0, 0]],
    )
    e0 = sim.energy()["total"]
    steps_in = 0
    for _ in range(200):
        sim.step(50)
        pp, _ = sim.contacts()
        steps_in += 50 * pp
        if steps_in and not pp:
            break
    e1 = sim.energy()["total"]
    return _result(
        "energy",
        e1,
        e0,
        0.005,
        "oblique collision of spinning spheres, no damping, no sliding: kinetic energy after vs before [J]",
        contact_steps=steps_in,
        contacts_at_end=pp,
    )


def case_rolling() -> CaseResult:
    """A sphere launched sliding on a plane reaches pure rolling at 5/7 of its speed."""
    mu, v0, g = 0.3, 0.3, 9.81
    table = _table(LinearContact(kn=KN, ks=KN * 2 / 7, mu=mu, beta=0.3, beta_s=0.3))
    sim = _sim(table, domain=((-0.2, -0.2, -0.2), (0.5, 0.2, 0.2)), dt=5e-6)
    from ..effects import Gravity

    sim.add_force(Gravity((0, 0, -g)))
    m = RHO * 4 / 3 * math.pi * R**3
    z0 = R - m * g / KN
    sim.add_wall(Plane((0, 0, 0), (0, 0, 1), "wall"))
    sim.add_particles([[0, 0, z0]], R, "ball", v=[[v0, 0, 0]])
    t_roll = 2 * v0 / (7 * mu * g)
    sim.run(until=2.0 * t_roll)
    v = float(sim.state.v.to_numpy()[0, 0])
    w = float(sim.state.w.to_numpy()[0, 1])
    return _result(
        "rolling",
        v,
        5 / 7 * v0,
        0.02,
        "sphere sliding on a plane with friction: final speed vs 5/7 v0 [m/s]",
        omega_r=w * R,
        t_roll=t_roll,
    )


def case_coulomb() -> CaseResult:
    """While sliding, the tangential force equals mu F_n; it never exceeds it."""
    mu, v0, g = 0.3, 0.3, 9.81
    table = _table(LinearContact(kn=KN, ks=KN * 2 / 7, mu=mu, beta=0.0))
    sim = _sim(table, domain=((-0.2, -0.2, -0.2), (0.5, 0.2, 0.2)), dt=5e-6)
    from ..effects import Gravity

    sim.add_force(Gravity((0, 0, -g)))
    m = RHO * 4 / 3 * math.pi * R**3
    sim.add_wall(Plane((0, 0, 0), (0, 0, 1), "wall"))
    sim.add_particles([[0, 0, R - m * g / KN]], R, "ball", v=[[v0, 0, 0]])
    ratios = []
    t_roll = 2 * v0 / (7 * mu * g)
    while sim.time < 0.8 * t_roll:
        sim.step(1)
        f = -sim.wall_forces()[0]  # force on the ball
        z = float(sim.state.x[0][2])
        fn_lin = KN * (R - z)
        if fn_lin > 0:
            ratios.append(math.hypot(f[0], f[1]) / (mu * fn_lin))
    ratios = np.array(ratios)
    return _result(
        "coulomb",
        float(ratios.max()),
        1.0,
        1e-6,
        "sphere sliding on a plane: max |F_s| / (mu F_n) over the sliding phase",
        mean_ratio=float(ratios.mean()),
        steps=len(ratios),
    )
