"""Sleeping particles (contact/sleep.py, Simulation(sleep=True)): closed forms of two-ball
impacts on a sleeper, and the skip of a pair of sleepers."""

import math

import numpy as np
import pytest

from taichi_shotcrete import runtime
from taichi_shotcrete.errors import SettingError
from taichi_shotcrete.verification.common import KN, RHO, LinearContact, R, _sim, _table


def _pair(v_in, sleep, wake=0.1, beta=0.0, steps=6000):
    """Ball 1 flies at ball 0 (at rest, asleep when ``sleep``) along x at ``v_in`` [m/s]; returns
    (v0, v1, x0 shift, steps in contact, dt, sim)."""
    runtime.ensure_init()
    m = RHO * 4 / 3 * math.pi * R**3
    dt = math.pi * math.sqrt(0.5 * m / KN) / 2000
    sim = _sim(_table(LinearContact(kn=KN, ks=KN * 2 / 7, mu=0.3, beta=beta)), dt=dt, sleep=sleep)
    sim.add_particles([(0.0, 0, 0), (-2 * R - 1e-6, 0, 0)], R, "ball", v=[(0, 0, 0), (v_in, 0, 0)])
    if sleep:
        sim.set_wake_speed(wake)
        assert sim.put_to_sleep([0]) == 1
    in_contact = 0
    for _ in range(steps):
        sim.step(1)
        x = sim.state.x.to_numpy()[:2]
        if np.linalg.norm(x[0] - x[1]) < 2 * R:
            in_contact += 1
        elif in_contact:
            break
    v = sim.state.v.to_numpy()[:2]
    return v[0], v[1], float(sim.state.x.to_numpy()[0][0]), in_contact, dt, sim


def test_a_hard_hit_wakes_the_sleeper_and_the_impact_is_the_awake_one():
    """Above the wake speed the sleeper wakes at first touch: equal elastic balls swap
    velocities, exactly as without sleeping."""
    a0, a1, _, na, _, _ = _pair(1.0, sleep=False)
    s0, s1, _, ns, _, sim = _pair(1.0, sleep=True)
    assert not sim.asleep()[0]
    np.testing.assert_allclose(s0, a0, atol=1e-12)
    np.testing.assert_allclose(s1, a1, atol=1e-12)
    assert ns == na
    assert s0[0] == pytest.approx(1.0, rel=1e-3) and abs(s1[0]) < 1e-3


def test_a_soft_touch_bounces_off_the_sleeper_as_off_an_immovable_ball():
    """Below the wake speed the sleeper stays asleep and does not move: the elastic ball comes
    back at its own speed after a contact of pi sqrt(m / kn) (its own mass, not the pair's
    reduced mass)."""
    v_in = 0.05
    s0, s1, x0, n, dt, sim = _pair(v_in, sleep=True, wake=0.1)
    assert sim.asleep()[0]
    assert x0 == 0.0 and np.all(s0 == 0.0)
    assert s1[0] == pytest.approx(-v_in, rel=1e-3)
    m = RHO * 4 / 3 * math.pi * R**3
    assert n * dt == pytest.approx(math.pi * math.sqrt(m / KN), rel=2e-3)


def test_two_pressed_sleepers_stay_put_and_wake_all_releases_them():
    runtime.ensure_init()
    sim = _sim(_table(LinearContact(kn=KN, ks=KN * 2 / 7, mu=0.3, beta=0.0)), dt=1e-6, sleep=True)
    sim.add_particles([(0.0, 0, 0), (2 * R - 1e-5, 0, 0)], R, "ball")  # overlapping by 10 um
    sim.put_to_sleep([0, 1])
    sim.step(200)
    x = sim.state.x.to_numpy()[:2]
    assert x[0][0] == 0.0 and x[1][0] == 2 * R - 1e-5
    sim.wake_all()
    sim.step(200)
    x = sim.state.x.to_numpy()[:2]
    assert x[1][0] - x[0][0] > 2 * R - 1e-5  # pushed apart once awake


def test_the_last_steps_force_is_kept_for_the_balance_test():
    """With keep_force compiled in, f_last holds each particle's force of the last step before
    damping (the accumulator itself is cleared): two balls pressed by 10 um push each other
    with kn 1e-5 along the line of centres.  Without it there is no such field."""
    runtime.ensure_init()
    table = _table(LinearContact(kn=KN, ks=KN * 2 / 7, mu=0.3, beta=0.0))
    assert _sim(table, dt=1e-9, sleep=True).state.f_last is None
    sim = _sim(table, dt=1e-9, sleep=True, keep_force=True)
    sim.add_particles([(0.0, 0, 0), (2 * R - 1e-5, 0, 0)], R, "ball")
    sim.step(1)
    f = sim.state.f_last.to_numpy()[:2]
    np.testing.assert_allclose(f, [[-KN * 1e-5, 0, 0], [KN * 1e-5, 0, 0]], rtol=1e-9, atol=1e-12 * KN)
    assert np.all(sim.state.f.to_numpy()[:2] == 0.0)


def test_sleep_settings_need_a_simulation_built_for_it():
    runtime.ensure_init()
    sim = _sim(_table(LinearContact(kn=KN, ks=KN * 2 / 7, mu=0.3, beta=0.0)), dt=1e-6)
    with pytest.raises(SettingError, match="sleep=True"):
        sim.put_to_sleep([0])
    assert not sim.asleep().any()
    sim2 = _sim(_table(LinearContact(kn=KN, ks=KN * 2 / 7, mu=0.3, beta=0.0)), dt=1e-6, sleep=True)
    with pytest.raises(SettingError, match="wake_speed"):
        sim2.set_wake_speed(0.0)
