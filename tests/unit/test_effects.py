"""Candidate effects of issue 7 against closed forms (docs/physics.md §5).

Air jet: the centreline law and Gaussian profile, Schiller-Naumann drag on a sphere (both
branches), and the relaxation of a free sphere towards the air speed (Newton and Stokes
regimes).  Rolling resistance (CDT): the torque of one contact, and a sphere rolling on a
plane decelerating at (5/7) mu_r g.  Cushion and angle coupling: the settings reach the
contact table and the launch velocities as documented.  Bad settings name the setting.
"""

import math

import numpy as np
import pytest

import taichi_shotcrete as ts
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
    cases = [
        (0.5e-3, (0.1, 0.0, 0.0)),
        (0.5e-3, (1.0, -2.0, 0.5)),
        (2e-3, (3.0, 0.0, 0.0)),
        (5e-3, (20.0, 0.0, 0.0)),
        (12.5e-3, (-5.0, 8.0, 1.0)),
    ]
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
        self.sim = Simulation(
            t,
            ((-1.0, -0.5, -0.5), (10.0, 0.5, 0.5)),
            capacity=1,
            dt=1e-5,
            skin=0.1,
            radius_range=(20e-6, 5e-3),
        )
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
    roll_rig.reset(
        mur, [[0, 0, 0.05], [2 * R - delta, 0, 0.05]], [[0, 0, 0], [0, 0, 0]], [[0, 0, w0], [0, 0, -w0]]
    )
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


def test_bad_air_jet_and_rolling_parameters():
    with pytest.raises(SettingError, match="air_jet.diameter"):
        AirJet(diameter=0.0)
    with pytest.raises(SettingError, match="air_jet.speed"):
        AirJet().set(speed=3.0)
    with pytest.raises(SettingError, match="rolling_friction"):
        ts.LinearContact(rolling_friction=-0.1)


def test_per_particle_local_damping_in_free_fall():
    """PFC local damping on a falling ball leaves (1 - alpha) g (docs/physics.md §3).  A particle's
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
