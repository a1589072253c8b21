"""Wall geometry (walls.py): the reach of one-sided surfaces, the two-sided nozzle shell, the
disc-shaped plane, each against a closed form.

An elastic ball (no damping, no friction) that meets a face at speed v leaves it at speed v,
its centre reaching at most v sqrt(m / k_n) past the touching position.  A ball more than its
radius behind a one-sided surface feels nothing (before 2026-12-24 it was pulled in with a
force k_n times its distance); so does a ball beside a disc.
"""

import math

import numpy as np
import pytest
import taichi as ti

import taichi_shotcrete as ts
from taichi_shotcrete.errors import SettingError
from taichi_shotcrete.simulation import Simulation

R, RHO, DT, KN = 5e-3, 2500.0, 1e-6, 1e5
M = RHO * 4.0 / 3.0 * math.pi * R**3
BOX = ((-0.3, -0.3, -0.3), (0.3, 0.3, 0.3))
PIPE_R, SHELL = 0.0325, 0.005
V = 1.0  # impact speed [m/s]
DEPTH = V * math.sqrt(M / KN)  # the closed form's largest overlap


def table():
    t = ts.MaterialTable([ts.Material("ball", RHO), ts.Material("wall", RHO)])
    c = ts.LinearContact(kn=KN, ks=0.0, mu=0.0, beta=0.0)
    t.set_pair("ball", "ball", c)
    t.set_pair("ball", "wall", c)
    return t


@pytest.fixture(scope="module")
def sim():
    """One simulation for every case (walls are run-time values: compiled once)."""
    return Simulation(table(), BOX, capacity=1, dt=DT, max_walls=2)


def run(sim, walls, x, v, steps):
    """One ball from x at velocity v among ``walls``; returns the positions and velocities every step."""
    sim.walls.clear()
    for w in walls:
        sim.add_wall(w)
    sim.state.clear()
    sim.add_particles([x], R, "ball", v=[v])
    sim.contact_loops.hist_w.fill(0.0)
    xs, vs = [], []
    for _ in range(steps):
        sim.step(1)
        s = sim.state.snapshot()
        xs.append(s["x"][0].copy())
        vs.append(s["v"][0].copy())
    return np.array(xs), np.array(vs)


def pipe(thickness):
    return ts.Cone((-0.1, 0, 0), (1, 0, 0), PIPE_R, PIPE_R, 0.2, "wall", thickness=thickness)


def test_a_ball_far_outside_a_one_sided_pipe_or_behind_a_plane_feels_nothing(sim):
    # 0.1 m outside the pipe's surface, and 0.1 m behind a plane: at rest, no force
    for wall, x in (
        (pipe(0.0), (0.0, 0.0, PIPE_R + 0.1)),
        (ts.Plane((0, 0, 0), (0, 0, 1), "wall"), (0, 0, -0.1)),
    ):
        xs, vs = run(sim, [wall], x, (0.0, 0.0, 0.0), 5)
        assert np.abs(vs).max() == 0.0, wall
        np.testing.assert_array_equal(xs[-1], x)


def test_a_ball_just_across_a_one_sided_surface_is_still_pushed_back(sim):
    # half a radius across the pipe's surface: pushed back inside, as before, leaving with
    # the spring's energy, speed 1.5 R sqrt(k / m)
    xs, vs = run(sim, [pipe(0.0)], (0.0, 0.0, PIPE_R + 0.5 * R), (0.0, 0.0, 0.0), 300)
    assert xs[-1][2] < PIPE_R - R
    assert vs[-1][2] == pytest.approx(-1.5 * R * math.sqrt(KN / M), rel=1e-3)


@pytest.mark.parametrize("inside", [True, False])
def test_a_ball_bounces_elastically_off_either_face_of_the_shell(sim, inside):
    # towards the inner face from inside, or onto the outer face from outside, radially
    if inside:
        z0, v, touch = PIPE_R - R - 1e-4, V, PIPE_R - R
    else:
        z0, v, touch = PIPE_R + SHELL + R + 1e-4, -V, PIPE_R + SHELL + R
    xs, vs = run(sim, [pipe(SHELL)], (0.0, 0.0, z0), (0.0, 0.0, v), 800)
    deepest = xs[:, 2].max() - touch if inside else touch - xs[:, 2].min()
    assert deepest == pytest.approx(DEPTH, rel=0.02)
    assert vs[-1][2] == pytest.approx(-v, rel=1e-3)  # elastic, reversed
    assert np.abs(vs[-1][:2]).max() < 1e-9


def test_the_shells_inner_face_is_the_one_sided_surface(sim):
    # away from the rims a ball inside meets the shell as it meets the one-sided pipe, step for step
    x0, v0 = (0.0, 0.0, PIPE_R - R - 1e-4), (0.0, 0.0, V)
    a, _ = run(sim, [pipe(0.0)], x0, v0, 600)
    b, _ = run(sim, [pipe(SHELL)], x0, v0, 600)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def test_a_disc_acts_on_its_face_not_beside_it(sim):
    disc = ts.Plane((0, 0, 0), (0, 0, 1), "wall", radius=0.04)
    # on the disc: an elastic bounce
    xs, vs = run(sim, [disc], (0.0, 0.0, R + 1e-4), (0.0, 0.0, -V), 800)
    assert R - xs[:, 2].min() == pytest.approx(DEPTH, rel=0.02)
    assert vs[-1][2] == pytest.approx(V, rel=1e-3)
    # beside it (the foot 0.05 m from the centre), touching its plane: nothing
    xs, vs = run(sim, [disc], (0.05, 0.0, R - 1e-4), (0.0, 0.0, -V), 400)
    assert vs[-1][2] == -V


def test_bad_wall_dimensions_are_refused_by_name():
    with pytest.raises(SettingError, match="cone.thickness"):
        ts.Cone((0, 0, 0), (1, 0, 0), 0.03, 0.02, 0.1, "wall", thickness=-1e-3)
    with pytest.raises(SettingError, match="plane.radius"):
        ts.Plane((0, 0, 0), (0, 0, 1), "wall", radius=float("nan"))


@ti.data_oriented
class _Reach:
    """Wall w's quick reject (``out_of_reach``) and full query (``surface``, ``reaches``) at points."""

    def __init__(self, walls, n):
        self.walls = walls
        self.x = ti.Vector.field(3, ti.f64, n)
        self.far = ti.field(ti.i32, n)
        self.touch = ti.field(ti.i32, n)

    @ti.kernel
    def query(self, w: ti.i32, r: ti.f64):
        for k in self.x:
            self.far[k] = 1 if self.walls.out_of_reach(w, self.x[k], r) else 0
            sd, _, _ = self.walls.surface(w, self.x[k])
            self.touch[k] = 1 if self.walls.reaches(sd, r) else 0


@pytest.mark.parametrize("thickness", [0.0, SHELL])
def test_the_quick_reject_never_drops_a_contact(sim, thickness):
    """Balls scattered about a converging cone's ends: every one that the quick reject drops is
    out of reach by the full query too, and the reject drops those beyond the ends."""
    sim.walls.clear()
    cone = ts.Cone((-0.1, 0, 0), (1, 0, 0), PIPE_R, 0.5 * PIPE_R, 0.2, "wall", thickness=thickness)
    w = sim.add_wall(cone)
    rng = np.random.default_rng(7)
    n = 20000
    pts = np.column_stack(
        [rng.uniform(-0.13, 0.13, n), rng.uniform(-0.05, 0.05, n), rng.uniform(-0.05, 0.05, n)]
    )
    q = _Reach(sim.walls, n)
    q.x.from_numpy(pts)
    q.query(w, R)
    far, touch = q.far.to_numpy() == 1, q.touch.to_numpy() == 1
    assert touch.sum() > 500  # the scatter reaches the surface
    assert not (far & touch).any()
    dr, half = -0.5 * PIPE_R, thickness / 2
    s0 = -0.1 - dr / math.hypot(0.2, dr) * half  # the shell's mid generator starts off the apex
    m = 1.01 * (R + half)
    beyond = (pts[:, 0] < s0 - m) | (pts[:, 0] > s0 + 0.2 + m)
    assert far[beyond].all() and not far[~beyond & (np.abs(pts[:, 0]) < 0.09)].any()
