"""Verification cases: each runs a small simulation and compares with a closed form.

``shotcrete verify`` prints them; the tests call the same functions.  Every case returns a
:class:`CaseResult` with the measured value, the closed-form value, the relative error
(absolute where the expected value is 0, as for conservation errors), the tolerance and
pass/fail.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Callable

import numpy as np

from . import runtime
from .materials import LinearContact, Material, MaterialTable
from .walls import Cone, Plane

R = 2.5e-3  # [m] ball radius used by the single-contact cases
RHO = 1500.0  # [kg/m^3]
KN = 1e5  # [N/m]


@dataclass
class CaseResult:
    name: str
    measured: float
    expected: float
    rel_error: float
    tolerance: float
    passed: bool
    description: str = ""
    details: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return asdict(self)


def _result(name, measured, expected, tol, description, relative=True, **details) -> CaseResult:
    if relative and expected != 0:
        err = abs(measured - expected) / abs(expected)
    else:
        err = abs(measured - expected)
    return CaseResult(name, float(measured), float(expected), float(err), float(tol),
                      bool(err <= tol), description, details)


def _table(contact: LinearContact, wall: LinearContact | None = None) -> MaterialTable:
    mats = [Material("ball", RHO, 0.0), Material("wall", RHO, 0.0)]
    t = MaterialTable(mats)
    t.set_pair("ball", "ball", contact)
    t.set_pair("ball", "wall", wall if wall is not None else contact)
    return t


def _sim(table, domain=((-0.1, -0.1, -0.1), (0.1, 0.1, 0.1)), capacity=16, dt=None, **kw):
    from .simulation import Simulation

    runtime.ensure_init()
    return Simulation(table, domain, capacity=capacity, dt=dt, **kw)


def restitution_closed_form(beta: float) -> float:
    """Linear spring-dashpot: e = exp(-beta pi / sqrt(1 - beta^2))."""
    return math.exp(-beta * math.pi / math.sqrt(1.0 - beta * beta))


def duration_closed_form(kn: float, m_c: float, beta: float) -> float:
    """Linear spring-dashpot contact duration t_c = pi / (omega_0 sqrt(1 - beta^2))."""
    return math.pi / (math.sqrt(kn / m_c) * math.sqrt(1.0 - beta * beta))


# ---------------------------------------------------------------- impacts
def _pair_impact(beta: float = 0.3, v0: float = 1.0):
    table = _table(LinearContact(kn=KN, ks=KN * 2 / 7, mu=0.3, beta=beta))
    m = RHO * 4 / 3 * math.pi * R**3
    tc = duration_closed_form(KN, m / 2, beta)
    sim = _sim(table, dt=tc / 2000)
    gap0 = 2e-6
    sim.add_particles([[-R - gap0, 0, 0], [R + gap0, 0, 0]], R, "ball",
                      v=[[v0 / 2, 0, 0], [-v0 / 2, 0, 0]])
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
    return _result("restitution_pp", e, restitution_closed_form(beta), 0.01,
                   "two-sphere head-on impact: coefficient of restitution vs exp(-beta pi/sqrt(1-beta^2))",
                   beta=beta)


def case_duration_pp() -> CaseResult:
    beta = 0.3
    _, t, tc = _pair_impact(beta)
    return _result("duration_pp", t, tc, 0.01,
                   "two-sphere head-on impact: contact duration vs pi/(omega_0 sqrt(1-beta^2))", beta=beta)


def _wall_impact(wall, x0, v0, beta=0.3, mu=0.0, steps=20000):
    """Fire one ball at a wall; returns (outgoing velocity, steps in contact, dt, sim)."""
    table = _table(LinearContact(kn=KN, ks=KN * 2 / 7, mu=mu, beta=beta))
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
    return sim.state.v.to_numpy()[0], steps_in, float(sim.dt[None]), tc


def case_restitution_wall() -> CaseResult:
    beta = 0.3
    v, _, _, _ = _wall_impact(Plane((0, 0, 0), (0, 0, 1), "wall"), (0, 0, R + 2e-6), (0, 0, -1.0), beta)
    return _result("restitution_wall", v[2] / 1.0, restitution_closed_form(beta), 0.01,
                   "sphere-plane normal impact: restitution vs closed form (m_c = m)", beta=beta)


def case_duration_wall() -> CaseResult:
    beta = 0.3
    _, n_in, dt, tc = _wall_impact(Plane((0, 0, 0), (0, 0, 1), "wall"), (0, 0, R + 2e-6), (0, 0, -1.0), beta)
    return _result("duration_wall", n_in * dt, tc, 0.01,
                   "sphere-plane normal impact: contact duration vs closed form (m_c = m)", beta=beta)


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
    return _result("plane_tilted", measured, expected, 0.01,
                   "oblique frictionless impact on a 30 deg plane: outgoing angle from the normal [deg]",
                   v_out=v.tolist())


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
    return _result("cone_inside", measured, expected, 0.01,
                   "radial frictionless impact on the inside of a 5.7 deg (half angle) cone: "
                   "outgoing angle from the local normal [deg]", half_angle_deg=cone.half_angle_deg,
                   v_out=v.tolist())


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
    L_scale = float((s["m"] * np.linalg.norm(np.cross(s["x"], s["v"]), axis=1)).sum()
                    + (s["inertia"] * np.linalg.norm(s["w"], axis=1)).sum())
    seen = 0
    for _ in range(30):
        sim.step(100)
        seen += sim.contacts()[0]
    p1, L1 = sim.momentum()
    err = max(np.linalg.norm(p1 - p0) / p_scale, np.linalg.norm(L1 - L0) / L_scale)
    return _result("momentum", err, 0.0, 1e-9,
                   "40 spinning spheres colliding with friction and dashpots, no walls/gravity/local "
                   "damping: relative change of total linear and angular momentum (f64)",
                   relative=False, neighbour_builds=sim.nbr.builds, contacts_sampled=seen)


def case_energy() -> CaseResult:
    """Oblique collision of two spinning spheres, no damping, sticking friction."""
    table = _table(LinearContact(kn=KN, ks=KN * 2 / 7, mu=10.0, beta=0.0))
    sim = _sim(table, dt=5e-8)
    dx = 0.5 * math.sqrt((2 * R) ** 2 - (1.2 * R) ** 2) + 1e-6
    sim.add_particles([[-dx, -0.6 * R, 0], [dx, 0.6 * R, 0]], R, "ball",
                      v=[[0.5, 0, 0], [-0.5, 0, 0]], w=[[0, 0, 100.0], [0, 50.0, 0]])
    e0 = sim.energy()["total"]
    steps_in = 0
    for _ in range(200):
        sim.step(50)
        pp, _ = sim.contacts()
        steps_in += 50 * pp
        if steps_in and not pp:
            break
    e1 = sim.energy()["total"]
    return _result("energy", e1, e0, 0.005,
                   "oblique collision of spinning spheres, no damping, no sliding: kinetic energy "
                   "after vs before [J]", contact_steps=steps_in, contacts_at_end=pp)


def case_rolling() -> CaseResult:
    """A sphere launched sliding on a plane reaches pure rolling at 5/7 of its speed."""
    mu, v0, g = 0.3, 0.3, 9.81
    table = _table(LinearContact(kn=KN, ks=KN * 2 / 7, mu=mu, beta=0.3, beta_s=0.3))
    sim = _sim(table, domain=((-0.2, -0.2, -0.2), (0.5, 0.2, 0.2)), dt=5e-6)
    from .effects import Gravity

    sim.add_force(Gravity((0, 0, -g)))
    m = RHO * 4 / 3 * math.pi * R**3
    z0 = R - m * g / KN
    sim.add_wall(Plane((0, 0, 0), (0, 0, 1), "wall"))
    sim.add_particles([[0, 0, z0]], R, "ball", v=[[v0, 0, 0]])
    t_roll = 2 * v0 / (7 * mu * g)
    sim.run(until=2.0 * t_roll)
    v = float(sim.state.v.to_numpy()[0, 0])
    w = float(sim.state.w.to_numpy()[0, 1])
    return _result("rolling", v, 5 / 7 * v0, 0.02,
                   "sphere sliding on a plane with friction: final speed vs 5/7 v0 [m/s]",
                   omega_r=w * R, t_roll=t_roll)


def case_coulomb() -> CaseResult:
    """While sliding, the tangential force equals mu F_n; it never exceeds it."""
    mu, v0, g = 0.3, 0.3, 9.81
    table = _table(LinearContact(kn=KN, ks=KN * 2 / 7, mu=mu, beta=0.0))
    sim = _sim(table, domain=((-0.2, -0.2, -0.2), (0.5, 0.2, 0.2)), dt=5e-6)
    from .effects import Gravity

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
    return _result("coulomb", float(ratios.max()), 1.0, 1e-6,
                   "sphere sliding on a plane: max |F_s| / (mu F_n) over the sliding phase",
                   mean_ratio=float(ratios.mean()), steps=len(ratios))


# ---------------------------------------------------------------- neighbour search
def _grid_case(name: str, ratio: float, n_small: int, n_large: int, seed: int) -> CaseResult:
    from .neighbor.brute import brute_force_pairs

    rng = np.random.default_rng(seed)
    r_small = 1e-3
    lo, hi = np.zeros(3), np.full(3, 0.08)
    rs = rng.uniform(r_small, 1.5 * r_small, n_small)
    rl = rng.uniform(0.5 * ratio * r_small, ratio * r_small, n_large) if n_large else np.zeros(0)
    r = np.concatenate([rs, rl])
    x = rng.uniform(lo, hi, (len(r), 3))
    # particles on fine-cell edges and on the domain faces
    skin = r_small
    h = 2 * min(r.max(), 2.0 * r.min()) + skin
    k = min(60, n_small)
    x[:k] = np.minimum(np.round(x[:k] / h) * h, hi)
    x[k : k + 10, 0] = lo[0]
    x[k + 10 : k + 20, 1] = hi[1]
    x[k + 20 : k + 30, 2] = hi[2] * (1 - 1e-15)
    table = _table(LinearContact(kn=KN))
    sim = _sim(table, domain=(lo, hi), capacity=len(r), dt=1e-7, max_neighbors=64, skin=skin)
    sim.add_particles(x, r, "ball")
    sim.prepare()

    def mismatches() -> tuple[int, int]:
        got = sim.nbr.pairs()
        active = sim.state.active.to_numpy()[: len(r)]
        want = brute_force_pairs(sim.state.x.to_numpy()[: len(r)], r, skin, active)
        a = {tuple(p) for p in got.tolist()}
        b = {tuple(p) for p in want.tolist()}
        return len(a ^ b) + (len(got) - len(a)), len(b)  # missing, extra, or listed twice

    bad1, pairs1 = mismatches()
    # move everything and rebuild: cells left by the first build must not leak into the second
    x2 = np.clip(x + rng.uniform(-4e-3, 4e-3, x.shape), lo, hi)
    sim.state.x.from_numpy(np.vstack([x2, np.zeros((sim.state.capacity - len(r), 3))]).astype(runtime.np_real()))
    sim._build()
    bad2, pairs2 = mismatches()
    return _result(name, bad1 + bad2, 0, 0, f"dense grid vs brute force, {len(r)} spheres, radius ratio "
                   f"{r.max() / r.min():.1f}, two builds: pairs missing, extra or repeated", relative=False,
                   pairs=[pairs1, pairs2], two_level=sim.nbr.two_level, removed=sim.removed_count)


def case_grid_mono() -> CaseResult:
    return _grid_case("grid_mono", 1.5, 3000, 0, 7)


def case_grid_poly12() -> CaseResult:
    return _grid_case("grid_poly12", 12.0, 3000, 60, 11)


CASES: dict[str, Callable[[], CaseResult]] = {
    "grid_mono": case_grid_mono,
    "grid_poly12": case_grid_poly12,
    "restitution_pp": case_restitution_pp,
    "duration_pp": case_duration_pp,
    "restitution_wall": case_restitution_wall,
    "duration_wall": case_duration_wall,
    "plane_tilted": case_plane_tilted,
    "cone_inside": case_cone_inside,
    "momentum": case_momentum,
    "energy": case_energy,
    "rolling": case_rolling,
    "coulomb": case_coulomb,
}


def run_cases(names: list[str] | None = None) -> list[CaseResult]:
    from .errors import SettingError
    from .materials import did_you_mean

    names = names or list(CASES)
    for n in names:
        if n not in CASES:
            raise SettingError("verify case", n, f"one of {', '.join(CASES)}", did_you_mean(n, CASES))
    return [CASES[n]() for n in names]
