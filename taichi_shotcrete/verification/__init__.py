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

from .. import runtime
from ..materials import LinearContact, Material, MaterialTable
from ..walls import Cone, Plane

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
    from ..simulation import Simulation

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
    return _result("rolling", v, 5 / 7 * v0, 0.02,
                   "sphere sliding on a plane with friction: final speed vs 5/7 v0 [m/s]",
                   omega_r=w * R, t_roll=t_roll)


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
    return _result("coulomb", float(ratios.max()), 1.0, 1e-6,
                   "sphere sliding on a plane: max |F_s| / (mu F_n) over the sliding phase",
                   mean_ratio=float(ratios.mean()), steps=len(ratios))


# ---------------------------------------------------------------- neighbour search
def _grid_case(name: str, ratio: float, n_small: int, n_large: int, seed: int,
               serial: bool | None = None) -> CaseResult:
    from ..neighbor.brute import brute_force_pairs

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
    sim = _sim(table, domain=(lo, hi), capacity=len(r), dt=1e-7, max_neighbors=64, skin=skin, serial=serial)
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
    return _grid_case("grid_poly12", 12.0, 3000, 60, 11, serial=False)  # the parallel (atomic) path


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


def check_names(names: list[str] | None) -> list[str]:
    """The case names to run (all by default); an unknown one raises, naming the known ones."""
    from ..errors import SettingError
    from ..materials import did_you_mean

    names = names or list(CASES)
    for n in names:
        if n not in CASES:
            raise SettingError("verify case", n, f"one of {', '.join(CASES)}", did_you_mean(n, CASES))
    return names


def run_cases(names: list[str] | None = None) -> list[CaseResult]:
    return [CASES[n]() for n in check_names(names)]


# ---------------------------------------------------------------- parallel bonds
KB = 1e10  # bond stiffness [Pa/m]
TEN = 1e6  # tensile strength [Pa]
COH = 1e6  # cohesion [Pa]


def _bond_table(fa_deg: float = 0.0, kn_contact: float = KN, local_damping: float = 0.0,
                ten: float = TEN, coh: float = COH):
    from ..materials import ParallelBond

    mats = [Material("mortar", RHO, local_damping), Material("wall", RHO), Material("aggregate", 2500.0)]
    t = MaterialTable(mats)
    c = LinearContact(kn=kn_contact, ks=kn_contact * 2 / 7, mu=0.3, beta=0.3)
    for a, b in (("mortar", "mortar"), ("mortar", "wall"), ("aggregate", "aggregate"),
                 ("aggregate", "wall"), ("aggregate", "mortar")):
        t.set_pair(a, b, c)
    pb = ParallelBond(kn=KB, ks=KB, ten=ten, coh=coh, fa_deg=fa_deg, lam=1.0, mcf=1.0)
    t.set_bond("mortar", "mortar", pb)
    t.set_bond("mortar", "wall", pb)
    return t


def _bonded_pair(dt: float = 2e-6, fa_deg: float = 0.0, gap: float = 0.0):
    sim = _sim(_bond_table(fa_deg), capacity=4, dt=dt, max_bonds=4)
    sim.add_particles([[-R - gap / 2, 0, 0], [R + gap / 2, 0, 0]], R, "mortar")
    made = sim.install_bonds(gap - 1e-9, gap + 1e-9)
    assert made == 1, made
    return sim


def _load_until_break(sim, max_steps: int):
    """Step until the bond breaks; returns the last intact bond record and steps taken."""
    last = None
    for k in range(max_steps):
        if int(sim.b_state[0, 0]) != 1:  # particle 0 owns the pair's only bond
            return last, k
        last = {"fn": float(sim.b_fn[0, 0]), "fs": np.array(sim.b_fs[0, 0].to_numpy()),
                "mt": float(sim.b_mt[0, 0]), "mb": np.array(sim.b_mb[0, 0].to_numpy())}
        sim.step(1)
    return last, max_steps


def case_bond_tension() -> CaseResult:
    """Bonded pair pulled apart at constant speed: F̄n = -k̄n Ā u, breaks at σ̄c Ā."""
    sim = _bonded_pair()
    udot, dt = 0.01, 2e-6
    sim.fix([0, 1])
    sim.state.v[1] = (udot, 0.0, 0.0)
    area = math.pi * R**2
    half = int(0.5 * TEN / KB / (udot * dt))
    sim.step(half)
    fn = float(sim.bonds()["fn"][0])
    elastic_err = abs(fn - (-KB * area * udot * dt * half)) / (KB * area * udot * dt * half)
    last, _ = _load_until_break(sim, 4 * half)
    peak = -float(last["fn"])
    step_inc = KB * area * udot * dt
    c = sim.bond_counts()
    res = _result("bond_tension", peak, TEN * area, step_inc / (TEN * area),
                  "bonded pair pulled apart: tensile force at break vs sigma_c A [N] "
                  "(tolerance: one step's increment)", elastic_rel_error=elastic_err, counts=c)
    res.passed = res.passed and elastic_err < 1e-6 and c["broken_tension"] == 1
    return res


def case_bond_shear() -> CaseResult:
    """Bonded pair sheared: breaks when |F̄s|/Ā reaches c̄ (phi = 0)."""
    sim = _bonded_pair()
    udot, dt = 0.01, 2e-6
    sim.fix([0, 1])
    sim.state.v[1] = (0.0, udot, 0.0)
    area = math.pi * R**2
    half = int(0.5 * COH / KB / (udot * dt))
    sim.step(half)
    fs = float(np.linalg.norm(sim.bonds()["fs"][0]))
    elastic_err = abs(fs - KB * area * udot * dt * half) / (KB * area * udot * dt * half)
    last, _ = _load_until_break(sim, 4 * half)
    tau = float(np.linalg.norm(last["fs"])) / area
    c = sim.bond_counts()
    res = _result("bond_shear", tau, COH, 0.01, "bonded pair sheared: shear stress at break vs "
                  "cohesion [Pa]", elastic_rel_error=elastic_err, counts=c)
    res.passed = res.passed and elastic_err < 1e-3 and c["broken_shear"] == 1
    return res


def case_bond_shear_compressed() -> CaseResult:
    """Under compression the shear strength rises: tau_c = c - sigma tan(phi), sigma < 0."""
    fa = 30.0
    sim = _bonded_pair(fa_deg=fa)
    dt, udot = 2e-6, 0.01
    sim.fix([0, 1])
    sim.state.v[1] = (-udot, 0.0, 0.0)  # press by 5e-5 m
    sim.step(int(5e-5 / (udot * dt)))
    sim.state.v[1] = (0.0, udot, 0.0)
    area = math.pi * R**2
    last, _ = _load_until_break(sim, 200000)
    tau = float(np.linalg.norm(last["fs"])) / area
    sigma = -float(last["fn"]) / area  # tension positive: negative here
    expected = COH - sigma * math.tan(math.radians(fa))
    c = sim.bond_counts()
    res = _result("bond_shear_compressed", tau, expected, 0.01,
                  "bonded pair pressed then sheared (phi = 30 deg): shear stress at break vs "
                  "c - sigma tan(phi) [Pa]", sigma=sigma, counts=c)
    res.passed = res.passed and sigma < -0.2 * COH and c["broken_shear"] == 1
    return res


def case_bond_bend() -> CaseResult:
    """Opposite spins about an axis normal to the bond: M̄b = k̄n Ī θ; breaks when
    |M̄b| R̄ / Ī reaches σ̄c."""
    sim = _bonded_pair()
    om = 1.0
    sim.fix([0, 1])
    sim.state.w[0] = (0.0, 0.0, om)
    sim.state.w[1] = (0.0, 0.0, -om)
    inertia = math.pi * R**4 / 4
    dt = 2e-6
    half = int(0.5 * TEN / (KB * R) / (2 * om * dt))
    sim.step(half)
    mb = float(np.linalg.norm(sim.bonds()["mb"][0]))
    elastic_err = abs(mb - KB * inertia * 2 * om * dt * half) / (KB * inertia * 2 * om * dt * half)
    last, _ = _load_until_break(sim, 4 * half)
    mb_break = float(np.linalg.norm(last["mb"]))
    c = sim.bond_counts()
    res = _result("bond_bend", mb_break, TEN * inertia / R, 0.001,
                  "bonded pair bent: bending moment at break vs sigma_c I / R [N m]",
                  elastic_rel_error=elastic_err, counts=c)
    res.passed = res.passed and elastic_err < 1e-6 and c["broken_tension"] == 1
    return res


def case_bond_twist() -> CaseResult:
    """Opposite spins about the bond axis: M̄t = k̄s J̄ θ; breaks when |M̄t| R̄ / J̄ reaches c̄."""
    sim = _bonded_pair()
    om = 1.0
    sim.fix([0, 1])
    sim.state.w[0] = (om, 0.0, 0.0)
    sim.state.w[1] = (-om, 0.0, 0.0)
    polar = math.pi * R**4 / 2
    dt = 2e-6
    half = int(0.5 * COH / (KB * R) / (2 * om * dt))
    sim.step(half)
    mt = abs(float(sim.bonds()["mt"][0]))
    elastic_err = abs(mt - KB * polar * 2 * om * dt * half) / (KB * polar * 2 * om * dt * half)
    last, _ = _load_until_break(sim, 4 * half)
    mt_break = abs(float(last["mt"]))
    c = sim.bond_counts()
    res = _result("bond_twist", mt_break, COH * polar / R, 0.001,
                  "bonded pair twisted: twisting moment at break vs c J / R [N m]",
                  elastic_rel_error=elastic_err, counts=c)
    res.passed = res.passed and elastic_err < 1e-6 and c["broken_shear"] == 1
    return res


def case_bond_freq() -> CaseResult:
    """A free bonded pair vibrates axially at omega = sqrt(k̄n Ā / m_c)."""
    g0 = 1e-5
    m = RHO * 4 / 3 * math.pi * R**3
    om = math.sqrt(KB * math.pi * R**2 / (m / 2))
    period = 2 * math.pi / om
    sim = _bonded_pair(dt=period / 400, gap=g0)
    v0 = 0.1 * g0 * om
    sim.state.v[0] = (-v0 / 2, 0.0, 0.0)
    sim.state.v[1] = (v0 / 2, 0.0, 0.0)
    d0 = 2 * R + g0
    sep = []
    for _ in range(2000):
        sim.step(1)
        x = sim.state.x.to_numpy()[:2]
        sep.append(x[1, 0] - x[0, 0] - d0)
    sep = np.array(sep)
    t = (np.arange(len(sep)) + 1) * float(sim.dt[None])
    up = np.flatnonzero((sep[:-1] < 0) & (sep[1:] >= 0))
    tc = t[up] - sep[up] * (t[up + 1] - t[up]) / (sep[up + 1] - sep[up])
    measured = float(np.diff(tc).mean())
    return _result("bond_freq", measured, period, 0.01,
                   "free bonded pair: period of axial vibration vs 2 pi sqrt(m_c / (kn_bar A)) [s]",
                   periods=len(tc) - 1, amplitude=float(np.abs(sep).max()))


def case_bond_wall() -> CaseResult:
    """A mortar ball bonded under a ceiling holds against gravity (F̄n = -m g), and breaks off
    in tension when gravity is ramped past sigma_c A / m."""
    from ..effects import Gravity

    sim = _sim(_bond_table(local_damping=0.7), capacity=2, dt=2e-6, max_bonds=2)
    grav = Gravity((0, 0, -9.81))
    sim.add_force(grav)
    sim.add_wall(Plane((0, 0, 0), (0, 0, -1), "wall"))
    sim.add_particles([[0, 0, -R]], R, "mortar")
    assert sim.install_bonds(-1e-9, 1e-9) == 1
    m = RHO * 4 / 3 * math.pi * R**3
    sim.step(5000)
    held = float(sim.bonds()["fn"][0]) / (-m * 9.81)
    g_c = TEN * math.pi * R**2 / m
    g = 9.81
    g_break = None
    while g < 3 * g_c:
        g += g_c / 400
        grav.set((0, 0, -g))
        sim.step(25)
        if sim.bond_counts()["broken_tension"]:
            g_break = g
            break
    res = _result("bond_wall", g_break or float("inf"), g_c, 0.02,
                  "ball bonded under a ceiling, gravity ramped: gravity at pull-off vs "
                  "sigma_c A / m [m/s^2]", held_ratio=held)
    res.passed = res.passed and abs(held - 1) < 1e-3
    return res


def case_bond_contact() -> CaseResult:
    """A mortar ball that hits a wall forms a bond on contact and breaks it on rebound; two
    aggregate balls that collide never bond."""
    sim = _sim(_bond_table(ten=2e3, coh=2e3), capacity=4, dt=2e-7, max_bonds=2)
    sim.add_wall(Plane((0, 0, 0), (0, 0, 1), "wall"))
    sim.add_particles([[0, 0, R + 1e-5]], R, "mortar", v=[[0, 0, -1.0]])
    sim.add_particles([[0.02 - R - 1e-5, 0, 0.02], [0.02 + R + 1e-5, 0, 0.02]], R, "aggregate",
                      v=[[1.0, 0, 0], [-1.0, 0, 0]])
    sim.step(3000)
    c = sim.bond_counts()
    vz = float(sim.state.v[0][2])
    measured = c["formed"] + c["broken_tension"] + c["broken_shear"]
    res = _result("bond_contact", measured, 2, 0, "ball hits a wall: bonds formed + broken "
                  "(expect 1 + 1); colliding aggregate balls form none", relative=False,
                  counts=c, rebound_vz=vz)
    res.passed = res.passed and c["formed"] == 1 and vz > 0
    return res


CASES.update({
    "bond_tension": case_bond_tension,
    "bond_shear": case_bond_shear,
    "bond_shear_compressed": case_bond_shear_compressed,
    "bond_bend": case_bond_bend,
    "bond_twist": case_bond_twist,
    "bond_freq": case_bond_freq,
    "bond_wall": case_bond_wall,
    "bond_contact": case_bond_contact,
})
