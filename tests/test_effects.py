"""Candidate effects of issue 7 against closed forms (PHYSICS.md §5).

Air jet: the centreline law and Gaussian profile, Schiller-Naumann drag on a sphere (both
branches), and the relaxation of a free sphere towards the air speed (Newton and Stokes
regimes).  Rolling resistance (CDT): the torque of one contact, and a sphere rolling on a
plane decelerating at (5/7) mu_r g.  Cushion and angle coupling: the settings reach the
contact table and the launch velocities as documented.  Bad settings name the setting.
"""

import math

from dataclasses import replace

import numpy as np
import pytest

import taichi_shotcrete as ts
from taichi_shotcrete.calibration.candidates import CANDIDATES
from taichi_shotcrete.effects import AirJet, Gravity
from taichi_shotcrete.errors import SettingError
from taichi_shotcrete.simulation import Simulation

RHO_AIR, MU_AIR = 1.2, 1.8e-5
LN2 = math.log(2.0)


def ball_table(**contact):
    t = ts.MaterialTable([ts.Material("ball", 2500.0), ts.Material("wall", 2500.0)])
    c = ts.LinearContact(**{"kn": 1e5, "ks": 1e5 * 2 / 7, "mu": 0.5, "beta": 0.3, **contact})
    t.set_pair("ball", "ball", c)
    t.set_pair("ball", "wall", c)
    return t


BOX = ((-0.1, -0.1, -0.1), (0.3, 0.1, 0.1))


# ---------------------------------------------------------------- air jet: the flow field
def jet_reference(p, u0, d, b, s_rate, origin, axis):
    rel = p - origin
    s = rel @ axis
    r2 = ((rel - np.outer(s, axis)) ** 2).sum(1)
    uc = np.where(s > b * d, u0 * b * d / np.where(s > 0, s, 1.0), u0)
    rh = np.maximum(0.5 * d, s_rate * s)
    return (uc * np.exp(-LN2 * r2 / rh**2))[:, None] * axis


def test_jet_centreline_and_profile():
    sim = Simulation(ball_table(), BOX, capacity=2, dt=1e-5)
    axis = np.array([1.0, 1.0, 0.0]) / math.sqrt(2.0)
    origin = np.array([0.1, -0.2, 0.3])
    jet = AirJet(u0=30.0, diameter=0.05, origin=origin, axis=axis)
    sim.add_force(jet)
    side = np.array([0.0, 0.0, 1.0])
    pts = []
    for s in (-0.1, 0.0, 0.1, 0.29, 0.3, 0.5, 1.0, 2.0):
        for r in (0.0, 0.01, 0.025, 0.05, 0.1):
            pts.append(origin + s * axis + r * side)
    pts = np.array(pts)
    got = jet.air_velocity_at(pts)
    ref = jet_reference(pts, 30.0, 0.05, 5.8, 0.094, origin, axis)
    assert np.allclose(got, ref, rtol=1e-12, atol=1e-12)
    # the law itself at chosen points: core, far field (u0 B D / s), and half width
    on_axis = jet.air_velocity_at([origin + s * axis for s in (0.2, 0.58, 1.0)]) @ axis
    assert on_axis == pytest.approx([30.0, 15.0, 30.0 * 0.29 / 1.0], rel=1e-12)
    half = jet.air_velocity_at([origin + 1.0 * axis + 0.094 * side])[0] @ axis
    assert half == pytest.approx(0.5 * 30.0 * 0.29, rel=1e-12)
    # run-time changes, no recompilation: u0 = 0 is still air
    jet.set(u0=0.0)
    assert np.all(jet.air_velocity_at(pts) == 0.0)


# ---------------------------------------------------------------- air jet: the drag law
def sn_drag(w, d):
    wn = np.linalg.norm(w)
    re = RHO_AIR * wn * d / MU_AIR
    cd = 24.0 / re * (1 + 0.15 * re**0.687) if re <= 1000 else 0.44
    return 0.5 * RHO_AIR * cd * math.pi * d * d / 4 * wn * w, re


def test_schiller_naumann_drag_both_branches():
    sim = Simulation(ball_table(), BOX, capacity=8, dt=1e-5)
    jet = AirJet(u0=0.0, still_air=True)
    sim.add_force(jet)
    # in still air, a sphere with velocity v feels the drag of w = -v
    cases = [(0.5e-3, (0.1, 0.0, 0.0)), (0.5e-3, (1.0, -2.0, 0.5)), (2e-3, (3.0, 0.0, 0.0)),
             (5e-3, (20.0, 0.0, 0.0)), (12.5e-3, (-5.0, 8.0, 1.0))]
    for k, (r, v) in enumerate(cases):
        sim.add_particles([[0.05 * k, 0.0, 0.0]], r, "ball", v=[v])
    got = jet.forces()
    res = []
    for k, (r, v) in enumerate(cases):
        ref, re = sn_drag(-np.array(v), 2 * r)
        res.append(re)
        assert got[k] == pytest.approx(ref, rel=1e-12, abs=1e-18)
    assert min(res) < 10 and any(10 < x < 1000 for x in res) and max(res) > 1000
    # a sphere held in the jet core (u = u0 along the axis) feels drag of u0 - v
    jet.set(u0=30.0, still_air=False, diameter=0.05, core_B=20.0, origin=(-0.2, 0, 0))  # core 1 m
    got = jet.forces()
    for k, (r, v) in enumerate(cases):
        ref, _ = sn_drag(np.array([30.0, 0.0, 0.0]) - np.array(v), 2 * r)
        assert got[k] == pytest.approx(ref, rel=1e-12, abs=1e-18)
    # off: no force at all
    jet.set(u0=0.0, still_air=False)
    assert np.all(jet.forces() == 0.0)


class FreeRig:
    """One sphere released at rest on the axis of a jet whose core is far longer than its
    path (a uniform stream), built (and compiled) once for both drag regimes."""

    RHO_P = 200.0

    def __init__(self):
        t = ts.MaterialTable([ts.Material("ball", self.RHO_P), ts.Material("wall", self.RHO_P)])
        t.set_pair("ball", "ball", ts.LinearContact(kn=0.0, ks=0.0))  # never touches: no dt limit
        t.set_pair("ball", "wall", ts.LinearContact(kn=0.0, ks=0.0))
        self.sim = Simulation(t, ((-1.0, -0.5, -0.5), (10.0, 0.5, 0.5)), capacity=1, dt=1e-5, skin=0.1,
                              radius_range=(20e-6, 5e-3))
        self.jet = AirJet(u0=0.0, diameter=1.0, core_B=1000.0, origin=(-1.0, 0, 0))
        self.sim.add_force(self.jet)

    def run(self, r, u_air, dt, samples, v0=0.0, still_air=False):
        sim = self.sim
        sim.state.clear()
        sim.add_particles([[0.0, 0.0, 0.0]], r, "ball", v=[[v0, 0.0, 0.0]])
        self.jet.set(u0=u_air, still_air=still_air)
        sim.set_dt(dt)
        out, done = [], 0
        for t_s in samples:
            k = int(round(t_s / dt)) - done
            sim.step(k)
            done += k
            out.append(float(sim.state.v[0][0]))
        return np.array(out)


@pytest.fixture(scope="module")
def free_rig():
    return FreeRig()


def test_free_sphere_newton_regime(free_rig):
    """C_d = 0.44: dw/dt = -k w^2 with w = u - v, k = 0.5 rho_air 0.44 A / m, so
    v(t) = u - u / (1 + k u t) (sphere at rest at t = 0)."""
    r, rho_p, u = 5e-3, FreeRig.RHO_P, 30.0
    m = rho_p * 4 / 3 * math.pi * r**3
    k = 0.5 * RHO_AIR * 0.44 * math.pi * r * r / m
    t_half = 1.0 / (k * u)  # w = u / 2
    dt = 4e-5
    samples = [0.25 * t_half, 0.5 * t_half, t_half, 2.0 * t_half]
    v = free_rig.run(r, u, dt, samples)
    ref = np.array([u - u / (1 + k * u * (s - 0.5 * dt)) for s in samples])  # leapfrog: v at t - dt/2
    assert RHO_AIR * (u - v[-1]) * 2 * r / MU_AIR > 1000  # still the Newton branch at the end
    assert np.allclose(v, ref, rtol=0.01)
    assert np.abs(v / ref - 1).max() < 1e-3  # in fact far closer than the 1 % asked


def test_free_sphere_stokes_regime(free_rig):
    """Re << 1: C_d = 24/Re (1 + 0.15 Re^0.687) -> 24/Re, v(t) = u (1 - exp(-t/tau)),
    tau = rho_p d^2 / (18 mu)."""
    r, rho_p, u = 20e-6, FreeRig.RHO_P, 1e-4  # Re = 2.7e-4: the 0.15 Re^0.687 term is 5e-4
    tau = rho_p * (2 * r) ** 2 / (18 * MU_AIR)
    dt = tau / 200
    samples = [0.5 * tau, tau, 2 * tau, 3 * tau]
    v = free_rig.run(r, u, dt, samples)
    ref = u * (1 - np.exp(-(np.array(samples) - 0.5 * dt) / tau))
    assert np.allclose(v, ref, rtol=0.01)


def test_still_air_deceleration(free_rig):
    """Launched at v0 into still air (C_d = 0.44): dv/dt = -k v^2, so v(t) = v0 / (1 + k v0 t)
    and v(x) = v0 exp(-k x)."""
    r, u, v0 = 5e-3, 0.0, 20.0
    m = FreeRig.RHO_P * 4 / 3 * math.pi * r**3
    k = 0.5 * RHO_AIR * 0.44 * math.pi * r * r / m
    dt = 2e-5
    samples = [0.02, 0.05, 0.1]
    v = free_rig.run(r, u, dt, samples, v0=v0, still_air=True)
    ref = v0 / (1 + k * v0 * (np.array(samples) - 0.5 * dt))
    assert RHO_AIR * v[-1] * 2 * r / MU_AIR > 1000
    assert np.allclose(v, ref, rtol=0.01)
    x = float(free_rig.sim.state.x[0][0])
    assert math.log(1 + k * v0 * samples[-1]) / k == pytest.approx(x, rel=0.01)


# ---------------------------------------------------------------- rolling resistance
class RollRig:
    """Spheres on a plane under gravity, built (and compiled) once for the rolling tests."""

    def __init__(self, R=5e-3, dt=2e-5, kn=1e5, g=9.81):
        self.R, self.dt, self.kn, self.g = R, dt, kn, g
        self.table = ball_table(kn=kn, ks=kn * 2 / 7, beta=0.3, beta_s=0.3)
        self.sim = Simulation(self.table, BOX, capacity=2, dt=dt, rolling=True)  # mu_r set per test
        self.sim.add_wall(ts.Plane((0, 0, 0), (0, 0, 1), "wall"))
        self.sim.add_force(Gravity((0, 0, -g)))
        self.sim.add_particles([[0.0, 0.0, R]], R, "ball")

    def reset(self, mur, x, v, w):
        sim = self.sim
        for pair in (("ball", "wall"), ("ball", "ball")):
            self.table.set_pair(*pair, rolling_friction=mur)
        sim.push_parameters()
        sim.state.clear()
        sim.add_particles(x, self.R, "ball", v=v, w=w)
        sim.contact_loops.hist_w.fill(0.0)
        if sim.nbr is not None:
            sim.nbr.hist.fill(0.0)

    def run(self, mur, v0, t_end, chunk=50):
        sim, R = self.sim, self.R
        m = 2500.0 * 4 / 3 * math.pi * R**3
        # resting overlap, rolling without slip
        self.reset(mur, [[0.0, 0.0, R - m * self.g / self.kn]], [[v0, 0.0, 0.0]], [[0.0, v0 / R, 0.0]])
        ts_, xs, vs = [], [], []
        n_steps = int(round(t_end / self.dt))
        done = 0
        while done < n_steps:
            sim.step(chunk)
            done += chunk
            ts_.append(done * self.dt)
            xs.append(float(sim.state.x[0][0]))
            vs.append(float(sim.state.v[0][0]))
        return np.array(ts_), np.array(xs), np.array(vs)


@pytest.fixture(scope="module")
def roll_rig():
    return RollRig()


def test_rolling_torque_of_one_contact(roll_rig):
    """Two equal spheres pressed together, spinning opposite ways, roll on each other without
    slip: the only moment is the CDT couple, |M| = mu_r R_eff kn delta (R_eff = R/2), equal
    and opposite (gravity adds no moment; the pair is far above the plane)."""
    R, delta, kn, mur, w0, dt = roll_rig.R, 1e-5, roll_rig.kn, 0.2, 50.0, roll_rig.dt
    roll_rig.reset(mur, [[0, 0, 0.05], [2 * R - delta, 0, 0.05]], [[0, 0, 0], [0, 0, 0]],
                   [[0, 0, w0], [0, 0, -w0]])
    sim = roll_rig.sim
    inertia = sim.state.inertia.to_numpy()[:2]
    sim.step(1)
    w = sim.state.w.to_numpy()[:2]
    m_ref = mur * (R / 2) * kn * delta
    assert inertia[0] * (w[0, 2] - w0) / dt == pytest.approx(-m_ref, rel=1e-9)
    assert inertia[1] * (w[1, 2] + w0) / dt == pytest.approx(m_ref, rel=1e-9)
    assert np.allclose(w[:, :2], 0.0, atol=1e-12)


def test_rolling_resistance_sphere_on_plane(roll_rig):
    """Solid sphere rolling without slip on a flat plane under CDT with M = mu_r R m g:
    m a = F_t,  I a / R = -F_t R - M  =>  a = -M R / (I + m R^2) = -(5/7) mu_r g
    (I = 2/5 m R^2), so it stops after t = v0 / |a| at distance v0^2 / (2 |a|)."""
    g, mur, v0 = 9.81, 0.2, 0.3
    a = 5 / 7 * mur * g
    t_stop, s_stop = v0 / a, v0 * v0 / (2 * a)
    t, x, v = roll_rig.run(mur, v0, t_end=1.2 * t_stop)
    k = int(np.argmax(v <= 1e-3 * v0))  # first sample at rest
    assert v[k] <= 1e-3 * v0
    assert t[k] == pytest.approx(t_stop, rel=0.02)
    assert x[k] == pytest.approx(s_stop, rel=0.02)
    mid = (t > 0.2 * t_stop) & (t < 0.8 * t_stop)
    slope = np.polyfit(t[mid], v[mid], 1)[0]
    assert slope == pytest.approx(-a, rel=0.02)
    # after stopping it stays (within the shear spring's give)
    assert np.abs(x[t > 1.05 * t_stop] - x[k]).max() < 1e-3 * s_stop + 1e-6


def test_no_rolling_resistance_keeps_rolling(roll_rig):
    v0 = 0.3
    t, x, v = roll_rig.run(0.0, v0, t_end=0.05)
    assert v[-1] == pytest.approx(v0, rel=1e-3)
    assert x[-1] == pytest.approx(v0 * t[-1], rel=1e-3)


# ---------------------------------------------------------------- scene settings
def scene(**settings):
    from taichi_shotcrete.shotcrete import preset
    from taichi_shotcrete.shotcrete.scene import SprayScene

    return SprayScene(preset("quick").with_settings(settings), seed=1)


@pytest.fixture(scope="module")
def base_scene():
    return scene()


def test_defaults_are_off_and_registry_matches_settings():
    from taichi_shotcrete.shotcrete import SprayConfig

    cfg = SprayConfig().validate()
    assert cfg.exit_speed_m_s == cfg.speed_m_s and cfg.divergence_half_angle_deg == 0.0
    assert set(CANDIDATES) == {"air_jet", "cushion", "itz", "bond_on_impact", "rolling_resistance", "angle_coupling"}
    for name, cand in CANDIDATES.items():
        assert cand.name == name and cand.description
        for key, off in {**cand.off, **cand.fixed}.items():
            assert getattr(cfg, key) == off, key  # off = the default
        assert set(cand.off) == set(cand.ranges)
        for key, (lo, hi) in cand.ranges.items():
            assert lo <= cand.off[key] <= hi
            cfg.with_settings({key: lo})  # the sweep range validates
            cfg.with_settings({key: hi})


def test_default_scene_has_no_candidate_effect(base_scene):
    from taichi_shotcrete.config import paper_contact_table

    s = base_scene
    ref = paper_contact_table(s.cfg.stiffness_unit, s.cfg.strength_unit, s.cfg.local_damping)
    t = s.table  # the relaxation's table: bonds do not form yet
    for a in ("aggregate", "mortar", "wall"):
        for b in ("aggregate", "mortar", "wall"):
            i, j = ref.index(a), ref.index(b)
            if ref.has_pair(i, j):
                assert t.pair(t.index(a), t.index(b)) == ref.pair(i, j)
                rb = ref.bond(i, j)
                assert t.bond(t.index(a), t.index(b)) == (None if rb is None else replace(rb, form_on_contact=False))
    assert s.air_jet in s.sim.body_terms and s.air_jet.params["u0"] == 0.0 and not s.air_jet.on
    s = scene()  # launched: the module's base scene stays as built
    s.launch()
    t = s.table  # the spray's table: Table 6 as read, bonds form on contact
    for a in ("aggregate", "mortar", "wall"):
        for b in ("aggregate", "mortar", "wall"):
            i, j = ref.index(a), ref.index(b)
            if ref.has_pair(i, j):
                assert t.bond(t.index(a), t.index(b)) == ref.bond(i, j)
    v = s.sim.state.v.to_numpy()[: len(s.r)]
    assert np.all(v[:, 0] == s.cfg.speed_m_s) and np.all(v[:, 1:] == 0.0)
    assert not s.air_jet.on


def test_cushion_and_rolling_reach_the_contact_table(base_scene):
    base = base_scene
    s = scene(cushion_wall_bond_scale=0.25, cushion_wall_damping_scale=0.5, rolling_friction=0.1)
    t0, t = base.table, s.table
    ix = t.index
    mw0, mw = t0.bond(ix("mortar"), ix("wall")), t.bond(ix("mortar"), ix("wall"))
    assert (mw.ten, mw.coh) == (0.25 * mw0.ten, 0.25 * mw0.coh)
    assert (mw.kn, mw.ks, mw.lam) == (mw0.kn, mw0.ks, mw0.lam)
    for a in ("mortar", "aggregate"):
        p0, p = t0.pair(ix(a), ix("wall")), t.pair(ix(a), ix("wall"))
        assert p.beta == 0.5 * p0.beta and p.beta_s == 0.5 * p0.beta_s
        assert p.rolling_friction == 0.1
        # fresh concrete (particle-particle) unchanged but for rolling; the nozzle untouched
        for b in ("mortar", "aggregate"):
            q0, q = t0.pair(ix(a), ix(b)), t.pair(ix(a), ix(b))
            assert q.beta == q0.beta and q.rolling_friction == 0.1
            assert t.bond(ix(a), ix(b)) == t0.bond(ix(a), ix(b))
        assert t.pair(ix(a), ix("nozzle")) == t0.pair(ix(a), ix("nozzle"))
    # ... and the Taichi fields the step reads
    mur = s.sim.tables.rolling_friction.to_numpy()
    bn = s.sim.tables.beta.to_numpy()
    ten = s.sim.bond_store.ten.to_numpy()
    assert mur[ix("mortar"), ix("aggregate")] == 0.1 and mur[ix("mortar"), ix("nozzle")] == 0.0
    assert bn[ix("aggregate"), ix("wall")] == 0.5 * t0.pair(ix("aggregate"), ix("wall")).beta
    assert ten[ix("mortar"), ix("wall")] == 0.25 * mw0.ten


def test_itz_scales_only_the_aggregate_mortar_bond(base_scene):
    t0 = base_scene.table
    s = scene(itz_bond_scale=0.3)
    t = s.table
    ix = t.index
    am0, am = t0.bond(ix("aggregate"), ix("mortar")), t.bond(ix("aggregate"), ix("mortar"))
    assert (am.ten, am.coh) == (0.3 * am0.ten, 0.3 * am0.coh)
    assert (am.kn, am.ks, am.lam) == (am0.kn, am0.ks, am0.lam)
    for a, b in (("mortar", "mortar"), ("mortar", "wall")):
        assert t.bond(ix(a), ix(b)) == t0.bond(ix(a), ix(b))
    ten = s.sim.bond_store.ten.to_numpy()  # the Taichi field the bond law reads, both orders of the pair
    assert ten[ix("aggregate"), ix("mortar")] == ten[ix("mortar"), ix("aggregate")] == 0.3 * am0.ten
    assert ten[ix("mortar"), ix("mortar")] == t0.bond(ix("mortar"), ix("mortar")).ten


def test_itz_bond_breaks_at_the_scaled_strength(base_scene):
    """An aggregate and a mortar ball bonded with the scene's table at itz_bond_scale 0.3,
    pulled apart at constant speed: the bond breaks in tension at 0.3 sigma_c A
    (A = pi (lambda min(R1, R2))^2), to within one step's force increment."""
    from taichi_shotcrete.simulation import Simulation

    s = scene(itz_bond_scale=0.3)
    t = s.table
    bp = t.bond(t.index("aggregate"), t.index("mortar"))
    t0 = base_scene.table
    ref = t0.bond(t0.index("aggregate"), t0.index("mortar"))  # Table 6 as read, no ITZ
    sim = Simulation(t, ((-0.02, -0.02, -0.02), (0.02, 0.02, 0.02)), capacity=2, max_bonds=4, dt_safety=0.5)
    r = 2.5e-3
    sim.add_particles([[-r, 0, 0]], r, "aggregate")
    sim.add_particles([[r, 0, 0]], r, "mortar")
    assert sim.install_bonds(-1e-9, 1e-9) == 1
    sim.fix([0, 1])
    udot = 0.05
    sim.state.v[1] = (udot, 0.0, 0.0)
    area = math.pi * (bp.lam * r) ** 2
    dt = float(sim.dt[None])
    peak = 0.0
    for _ in range(200000):
        if int(sim.bond_store.status[0, 0]) != 1:
            break
        peak = max(peak, -float(sim.bond_store.fn[0, 0]))
        sim.step(1)
    assert sim.bond_counts()["broken_tension"] == 1
    inc = bp.kn * area * udot * dt
    assert bp.ten == pytest.approx(0.3 * ref.ten, rel=1e-15)
    assert abs(peak - bp.ten * area) <= inc + 1e-12 * bp.ten * area


def test_angle_coupling_launch_velocities():
    from taichi_shotcrete.shotcrete import SprayConfig
    from taichi_shotcrete.shotcrete.effect_settings import launch_velocities

    cfg = SprayConfig(contraction_angle_deg=8.0, angle_speed_coeff_per_deg=0.03, angle_ref_deg=6.0,
                      angle_divergence_coeff=0.5).validate()
    u = 20.0 * (1 + 0.03 * (8.0 - 6.0))
    assert cfg.exit_speed_m_s == pytest.approx(u, rel=1e-15)
    n = 40000
    v = launch_velocities(cfg, n, seed=3)
    assert np.all(v[:, 0] == cfg.exit_speed_m_s)  # the axial component is the formula, exactly
    # directions uniform over the cone's solid angle, half angle 0.5 x 8 = 4 deg
    theta = np.arctan2(np.hypot(v[:, 1], v[:, 2]), v[:, 0])
    c = np.cos(theta)
    c_d = math.cos(math.radians(4.0))
    assert theta.max() <= math.radians(4.0) + 1e-12
    mean, var = (1 + c_d) / 2, (1 - c_d) ** 2 / 12  # cos(theta) ~ U(cos theta_d, 1)
    assert abs(c.mean() - mean) < 4 * math.sqrt(var / n)
    assert c.var() == pytest.approx(var, rel=4 * math.sqrt(2 / n) + 0.01)
    phi = np.arctan2(v[:, 2], v[:, 1])
    sd = 4 * math.sqrt(0.5 / n)  # cos(phi), sin(phi) of a uniform phi: mean 0, variance 1/2
    assert abs(np.cos(phi).mean()) < sd and abs(np.sin(phi).mean()) < sd
    # the same seed gives the same directions; the scene's launch uses them
    assert np.array_equal(v, launch_velocities(cfg, n, seed=3))
    # in the scene (with the air jet on too: one scene for both)
    s = scene(contraction_angle_deg=8.0, angle_speed_coeff_per_deg=0.03, angle_divergence_coeff=0.5,
              air_jet_speed_m_s=30.0, air_jet_core_B=6.0, air_jet_spread=0.1)
    assert not s.air_jet.on  # relaxation sees no air
    s.launch()
    got = s.sim.state.v.to_numpy()[: len(s.r)]
    assert np.allclose(got, launch_velocities(s.cfg, len(s.r), s.seed), rtol=0, atol=1e-12)
    p = s.air_jet.params
    assert (p["u0"], p["core_B"], p["spread"]) == (30.0, 6.0, 0.1)
    assert p["diameter"] == 2 * s.cfg.outlet_radius_mm / 1e3
    assert p["origin"] == (0.0, 0.0, 0.0) and p["axis"] == (1.0, 0.0, 0.0)
    assert s.air_jet.air_velocity_at([[0.1, 0, 0]])[0] == pytest.approx([30.0, 0, 0], rel=1e-12)


@pytest.mark.parametrize("key, value", [
    ("air_jet_speed_m_s", "-1"), ("air_jet_core_B", "50"), ("air_jet_spread", "0"),
    ("air_drag_still", "maybe"), ("rolling_friction", "-0.1"), ("cushion_wall_bond_scale", "-1"), ("itz_bond_scale", "-0.5"),
    ("cushion_wall_damping_scale", "2.5"), ("angle_speed_coeff_per_deg", "0.5"),
    ("angle_speed_coeff_per_deg", "-0.2"), ("angle_ref_deg", "0"), ("angle_divergence_coeff", "4"),
    ("angle_divergence_coeff", "2.9"),
])
def test_bad_effect_settings_name_the_setting(key, value):
    from taichi_shotcrete.shotcrete import preset

    with pytest.raises(SettingError, match=f"'{key}'"):
        preset("quick").with_settings({key: value, "contraction_angle_deg": 20.0})


def test_bad_air_jet_and_rolling_parameters():
    with pytest.raises(SettingError, match="air_jet.diameter"):
        AirJet(diameter=0.0)
    with pytest.raises(SettingError, match="air_jet.speed"):
        AirJet().set(speed=3.0)
    with pytest.raises(SettingError, match="rolling_friction"):
        ts.LinearContact(rolling_friction=-0.1)


def test_per_particle_local_damping_in_free_fall():
    """PFC local damping on a falling ball leaves (1 - alpha) g (PHYSICS.md §3).  A particle's
    own value (``state.alpha_p`` >= 0, the scene's deposit damping) overrides its material's;
    -1 (the default) keeps the material's (here 0)."""
    g, alpha, steps, dt = 9.81, 0.7, 2000, 1e-5
    sim = Simulation(ball_table(kn=1e4, ks=1e4, beta=0.1, beta_s=0.1), BOX, capacity=2, dt=dt)
    sim.add_force(Gravity((0, 0, -g)))
    sim.add_particles([[0.0, -0.05, 0.0], [0.0, 0.05, 0.0]], 2e-3, "ball")
    a = sim.state.alpha_p.to_numpy()
    assert a[:2].tolist() == [-1.0, -1.0]
    a[0] = alpha
    sim.state.alpha_p.from_numpy(a)
    sim.step(steps)
    vz = sim.state.v.to_numpy()[:2, 2]
    t = steps * dt
    # the first step starts from v = 0, where sign(v) = 0 and nothing is damped
    assert vz[0] == pytest.approx(-g * dt * (1 + (steps - 1) * (1 - alpha)), rel=1e-9)
    assert vz[1] == pytest.approx(-g * t, rel=1e-9)
