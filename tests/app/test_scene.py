"""The spraying scene: mix grading, single-particle impacts, mass bookkeeping, the CLI."""

import math
import re

import numpy as np
import pytest

import taichi_shotcrete as ts
from taichi_shotcrete.errors import SettingError
from taichi_shotcrete.shotcrete import preset
from taichi_shotcrete.simulation import Simulation


def _single_impact(bond_strength: float | None):
    """One 15 mm aggregate fired at 5 m/s at a bare wall (paper Table 6, stiffness as kN/m)."""
    from taichi_shotcrete.config import paper_contact_table

    t = paper_contact_table(stiffness_unit="kN/m", local_damping=0.0)
    if bond_strength is not None:
        t.set_bond(
            "aggregate",
            "wall",
            ts.ParallelBond(kn=2e7, ks=1e7, ten=bond_strength, coh=bond_strength, lam=0.5),
        )
    sim = Simulation(t, ((-0.2, -0.2, -0.2), (0.05, 0.2, 0.2)), capacity=2, max_bonds=4, dt_safety=0.5)
    sim.add_wall(ts.Plane((0, 0, 0), (-1, 0, 0), "wall"))
    r = 7.5e-3
    sim.add_particles([[-r - 1e-4, 0, 0]], r, "aggregate", v=[[5.0, 0, 0]])
    fronts = []
    while sim.time < 0.02:
        sim.step(50)
        fronts.append(float(sim.state.x[0][0]) + r)
    # farthest the ball's front got from the wall during the second half
    return float(sim.state.v[0][0]), min(fronts[len(fronts) // 2 :]), sim.bond_counts()


def test_single_aggregate_rebounds_from_bare_wall():
    vx, front, c = _single_impact(None)
    assert vx < -0.5 and front < -0.02  # flies back
    assert c["formed"] == 0


def test_single_aggregate_sticks_with_strong_wall_bond():
    vx, front, c = _single_impact(1e8)
    assert c["formed"] == 1 and c["intact"] == 1
    assert front > -3e-3  # held within 3 mm of the wall: the soft bond spring still rings


def test_mass_bookkeeping_every_chunk():
    """sprayed = stuck + rebounded + in flight at every step: the engine never loses mass
    (active mass + removed mass stays the batch's mass), and the classes partition it."""
    from taichi_shotcrete.shotcrete import measure
    from taichi_shotcrete.shotcrete.scene import SprayScene

    cfg = preset("quick").with_settings(
        {"spray_distance_m": "0.15", "batch_length_m": "0.01", "relax_cycles": "50"}
    )
    sc = SprayScene(cfg, seed=4)
    total = sc.mass.sum()
    sc.relax()
    sc.launch()
    lates = []
    for _ in range(40):  # 22 ms: through the nozzle, the flight and the impact
        for _ in range(250):
            sc.sim.step(1)
            act = sc.sim.state.active.to_numpy()[: len(sc.mass)] != 0
            assert sc.mass[act].sum() + sc.sim.removed_mass == pytest.approx(total, rel=1e-12)
        sc.track()
        cls = measure.classify(sc)
        parts = cls["stuck"].astype(int) + cls["rebound"] + cls["in_nozzle"]
        assert (parts == 1).all()
        # the summary: stuck + rebounded = sprayed, and sprayed + late + in the nozzle = all
        s = measure.summarize(sc)
        assert s["mass_stuck_kg"] + s["mass_rebound_kg"] == pytest.approx(s["mass_sprayed_kg"], rel=1e-12)
        assert s["mass_sprayed_kg"] + s["late_kg"] + s["in_nozzle_kg"] == pytest.approx(total, rel=1e-12)
        lates.append(s["late_kg"])
    # mid-flight the batch is "late" (flying towards the wall); at the end of the chunks less so
    assert max(lates) > 0.5 * total and lates[-1] < max(lates)


def test_arrival_waits_for_slow_particles_unless_few():
    """The run does not wait for slow particles (< late_speed_m_s) while they are at most
    late_max_fraction of the batch, and waits for fast ones down to 0.5 % of it."""
    from taichi_shotcrete.shotcrete.stop_rules import arrived

    cfg = preset("quick")  # late_speed_m_s 5, late_max_fraction 0.05
    m = np.full(1000, 1e-3)
    vx = np.where(np.arange(1000) < 500, 2.0, 15.0)  # 0..499 slow, 500.. fast

    def flying(n_slow, n_fast):
        f = np.zeros(1000, bool)
        f[:n_slow] = True
        f[500 : 500 + n_fast] = True
        return f

    assert arrived(m, flying(49, 4), vx, cfg)  # 4.9 % slow, 0.4 % fast
    assert not arrived(m, flying(51, 0), vx, cfg)  # 5.1 % slow: that is the spray, wait
    assert not arrived(m, flying(0, 6), vx, cfg)  # 0.6 % fast
    assert not arrived(m, flying(1, 0), vx, cfg.with_settings({"late_max_fraction": 0.0}))
    assert arrived(m, flying(0, 0), vx, cfg.with_settings({"late_max_fraction": 0.0}))
    assert not arrived(m, flying(49, 0), vx, cfg.with_settings({"late_speed_m_s": 1.0}))  # now fast
    # a plug in the nozzle: 10 % of the batch, at rest it is not waited for, moving on it is
    nozzle = np.zeros(1000, bool)
    nozzle[900:] = True
    v = vx.copy()
    v[900:] = 0.05
    assert arrived(m, flying(0, 0), v, cfg, nozzle)
    v[900:] = 1.0
    assert not arrived(m, flying(0, 0), v, cfg, nozzle)


def test_deposit_at_rest_sees_a_sliding_layer():
    """Rattling in all directions is rest; a part of the layer sliding down the wall is not,
    even when most of the deposit is still (median speed 0)."""
    from taichi_shotcrete.shotcrete.stop_rules import deposit_at_rest

    cfg = preset("quick")  # rest_speed_m_s 0.5, rest_com_speed_m_s 0.05
    rng = np.random.default_rng(1)
    n = 4000
    m = rng.uniform(1e-4, 1e-3, n)
    d = rng.normal(size=(n, 3))
    v = 0.3 * d / np.linalg.norm(d, axis=1)[:, None]  # |v| = 0.3 m/s, random directions
    assert deposit_at_rest(m, v, cfg)
    assert not deposit_at_rest(m, 2.0 * v, cfg)  # median 0.6 m/s
    v2 = np.zeros((n, 3))
    v2[: int(0.4 * n), 2] = -0.5  # 40 % of the layer slides down at 0.5 m/s
    assert not deposit_at_rest(m, v2, cfg)
    assert deposit_at_rest(m, v2, cfg.with_settings({"rest_com_speed_m_s": 1.0}))  # the median alone
    # a deposit of 4 balls rattling at 0.3 m/s: the centre of mass moves, but that is rattling
    v4 = np.array([[0.3, 0, 0], [0, 0.3, 0], [0, 0, -0.3], [0, 0.3, 0]])
    assert deposit_at_rest(np.full(4, 1e-3), v4, cfg)
    assert not deposit_at_rest(np.full(4, 1e-3), np.tile([0.0, 0.0, -0.3], (4, 1)), cfg)  # all four slide


def test_rest_and_deposit_local_damping(tmp_path):
    """rest_local_damping is every mortar and aggregate particle's local damping from settle_s
    after the arrival on (before it, in flight, they carry spray_local_damping);
    deposit_local_damping is the stuck particles' own value (state.alpha_p), the others keep
    their material's (alpha_p = -1).  By default the deposit carries Table 4's 0.7, the rest
    rule none."""
    from taichi_shotcrete.shotcrete import measure
    from taichi_shotcrete.shotcrete.scene import SprayScene

    tiny = {
        "spray_distance_m": "0.15",
        "batch_length_m": "0.01",
        "relax_cycles": "50",
        "settle_s": "0.002",
        "max_time_s": "0.06",
    }
    assert preset("default").rest_local_damping == 0.0 and preset("default").deposit_local_damping == 0.7
    sc = SprayScene(
        preset("quick").with_settings(
            {
                **tiny,
                "rest_local_damping": "0.7",
                "deposit_local_damping": "0.6",
                "deposit_damping_delay_s": "0",
            }
        ),
        seed=4,
    )
    sc.relax()
    sc.launch()
    k = sc.table.index("mortar"), sc.table.index("aggregate")
    assert [float(sc.sim.tables.local_damping[i]) for i in k] == [0.0, 0.0]  # the jet is launched undamped
    out = sc.run(trace_csv=str(tmp_path / "trace.csv"))
    assert out["arrived_s"] is not None
    assert [float(sc.sim.tables.local_damping[i]) for i in k] == pytest.approx([0.7, 0.7])
    # the trace (shotcrete run --trace): its last row is the state the run measured at its stop
    from taichi_shotcrete.output.trace import plot_traces, read_trace
    from taichi_shotcrete.shotcrete.scene import TRACE_COLUMNS

    tr = read_trace(tmp_path / "trace.csv")
    assert tuple(tr) == TRACE_COLUMNS and len(tr["time_s"]) >= 3
    assert np.all(np.diff(tr["time_s"]) > 0) and tr["arrived"][-1] == 1
    assert out["stop_reason"] == "deposit at rest" and tr["time_s"][-1] == pytest.approx(out["simulated_s"])
    assert tr["rebound_pct"][-1] == pytest.approx(out["rebound_pct"], rel=1e-4)
    assert tr["spray_range_mm"][-1] == pytest.approx(out["spray_range_mm"], rel=1e-4)
    assert tr["stuck_kg"][-1] == pytest.approx(out["mass_stuck_kg"], rel=1e-4)
    assert (tmp_path / "trace.png").exists() is False
    plot_traces([tmp_path / "trace.csv"], tmp_path / "trace.png")
    assert (tmp_path / "trace.png").stat().st_size > 10_000
    n = len(sc.r)
    a = sc.sim.state.alpha_p.to_numpy()[:n]
    stuck = measure.classify(sc)["stuck"]
    assert stuck.any() and (~stuck).any()
    assert set(np.unique(a).tolist()) <= {-1.0, 0.6}
    # set at the last rest check, one chunk before the end at most: the same particles
    assert ((a == 0.6) == stuck).mean() > 0.95
    for key, bad in (
        ("rest_local_damping", "1.5"),
        ("deposit_local_damping", "1.5"),
        ("deposit_damping_delay_s", "1.5"),
        ("deposit_layer_m", "0"),
    ):
        with pytest.raises(SettingError, match=key):
            preset("quick").with_settings({key: bad})


def test_a_run_with_nothing_stuck_says_so(monkeypatch):
    """A run whose stuck set is empty once the spray has arrived (nothing held, or the whole
    deposit fell off) stops with stop_reason "nothing stuck", not "deposit at rest", and
    rebounds 100 %."""
    from taichi_shotcrete.shotcrete import measure
    from taichi_shotcrete.shotcrete.scene import SprayScene

    cfg = preset("quick").with_settings(
        {
            "spray_distance_m": "0.15",
            "batch_length_m": "0.01",
            "relax_cycles": "50",
            "settle_s": "0.002",
            "max_time_s": "0.06",
        }
    )

    def nothing_held(scene, snap=None):  # the wall holds nothing
        snap = scene.sim.state.snapshot() if snap is None else snap
        return measure.split(scene, snap, np.zeros(len(snap["x"]), dtype=bool))

    monkeypatch.setattr(measure, "classify", nothing_held)
    out = SprayScene(cfg, seed=4).run()
    assert out["stop_reason"] == "nothing stuck" and out["arrived_s"] is not None
    assert out["simulated_s"] < cfg.max_time_s and out["mass_stuck_kg"] == 0.0
    assert out["rebound_pct"] == pytest.approx(100.0)


def test_deposit_damping_waits_until_a_particle_has_stayed_stuck():
    """A particle is damped only once stuck at every check for deposit_damping_delay_s: one
    that touches the deposit at a check and is gone at the next (a bounce) never is, and
    leaving the deposit starts its clock again; and only within deposit_layer_m of the wall."""
    from types import SimpleNamespace

    from taichi_shotcrete.shotcrete.geometry import SprayGeometry
    from taichi_shotcrete.shotcrete.scene import SprayScene

    got = []
    sim = SimpleNamespace(
        time=0.0,
        state=SimpleNamespace(capacity=4, alpha_p=SimpleNamespace(from_numpy=lambda a: got.append(a.copy()))),
    )
    cfg = preset("quick").with_settings({"deposit_local_damping": "0.7"})
    fake = SimpleNamespace(cfg=cfg, sim=sim, _stuck_since=None, geometry=SprayGeometry.of(cfg, 1e-4))
    assert fake.cfg.deposit_damping_delay_s == 0.002
    seq = [
        (0.000, [1, 1, 0]),
        (0.001, [1, 0, 0]),
        (0.002, [1, 1, 0]),
        (0.003, [1, 1, 1]),
        (0.0045, [1, 1, 1]),
    ]
    for t, st in seq:
        sim.time = t
        SprayScene._damp_deposit(fake, np.array(st, bool))
    damped = [(a[:3] > 0).tolist() for a in got]
    assert damped == [
        [False] * 3,
        [False] * 3,
        [True, False, False],
        [True, False, False],
        [True, True, False],
    ]
    assert got[-1][3] == -1.0 and got[-1][0] == pytest.approx(0.7)  # beyond the particles: the material's
    # ... and only within deposit_layer_m (0.1 m) of the wall: a rope reaching out stays free
    assert fake.geometry.wall_normal == pytest.approx([-1.0, 0.0, 0.0], abs=1e-12)
    D = fake.cfg.spray_distance_m
    x = np.array([[D - 0.01, 0, 0], [D - 0.5, 0, 0], [D - 0.099, 0.2, 0]])
    sim.time = 0.01
    SprayScene._damp_deposit(fake, np.array([1, 1, 1], bool), x)
    assert (got[-1][:3] > 0).tolist() == [True, False, True]


def test_bond_zone_fraction_gates_bonding_by_distance_to_the_wall():
    """bond_on_impact (issue 7): with bond_zone_fraction f only particles past the outlet and
    within the last f of the spray distance D, x > D (1 - f), may form bonds; f = 1 leaves
    every particle past the outlet bondable (the paper's model)."""
    from taichi_shotcrete.shotcrete.scene import SprayScene

    D = 0.6
    sc = SprayScene(preset("quick").with_settings({"spray_distance_m": D, "relax_cycles": "50"}), seed=1)
    for f, want in ((1.0, [0, 1, 1, 1]), (0.2, [0, 0, 0, 1]), (0.5, [0, 0, 1, 1])):
        sc.cfg = sc.cfg.with_settings({"bond_zone_fraction": f})  # the rule reads the setting each chunk
        n = len(sc.r)
        x = np.zeros((sc.sim.state.capacity, 3))
        x[:4, 0] = [-0.05, 0.1, 0.35, 0.55]  # in the nozzle, early flight, mid flight, near the wall
        x[4:n, 0] = -0.1
        cap = sc.sim.state.capacity
        sc._update_bondable({"x": x, "v": np.zeros((cap, 3)), "active": np.ones(cap, dtype=np.int32)})
        assert sc.sim.state.bondable.to_numpy()[:4].tolist() == want, f
    with pytest.raises(SettingError, match="bond_zone_fraction"):
        preset("quick").with_settings({"bond_zone_fraction": "0"})


def test_bracket_stop_rule_holds_the_reported_rebound():
    """stop_rule = bracket: the run stops on the answers (or at the cap after the arrival), and
    the rebound it reports (measure's rule) lies in the bracket [R_lo, R_hi]: surely rebounded
    mass below it, surely rebounded plus undecided above it."""
    from taichi_shotcrete.shotcrete.scene import CHUNK, SprayScene

    cfg = preset("quick").with_settings(
        {
            "stop_rule": "bracket",
            "spray_distance_m": "0.2",
            "batch_length_m": "0.01",
            "relax_cycles": "300",
            "bond_strength_scale": "20",
            "stop_cap_s": "0.03",
        }
    )
    sc = SprayScene(cfg, seed=2)
    out = sc.run()
    lo, hi = out["rebound_bracket_pct"]
    assert out["stop_reason"] in ("answers decided", "bracket cap")
    assert lo - 1e-9 <= out["rebound_pct"] <= hi + 1e-9
    assert out["simulated_s"] <= out["arrived_s"] + cfg.stop_cap_s + 2 * CHUNK * out["dt_s"] + 1e-9


def _tiny_continuous(**changes):
    """A continuous spray small enough for a test: 0.1 kg in copies of a 0.008 m batch at 4 kg/s
    onto a wall 0.2 m away, with ``changes`` on top."""
    return preset("quick").with_settings(
        {
            "spray_mode": "continuous",
            "spray_distance_m": "0.2",
            "batch_length_m": "0.008",
            "relax_cycles": "300",
            "max_time_s": "0.12",
            "spray_mass_kg": "0.1",
            "feed_rate_kg_s": "4",
            "bond_strength_scale": "20",
        }
        | changes
    )


def test_continuous_spraying_feeds_copies_and_keeps_the_books():
    """spray_mode = continuous: the relaxed batch fed again at feed_rate_kg_s until spray_mass_kg,
    each copy at its time; every particle ends stuck, rebounded, late or in the nozzle (mass
    conserved); the rebound curve's sprayed mass grows to the whole spray."""
    from taichi_shotcrete.shotcrete.scene import SprayScene

    cfg = _tiny_continuous()
    sc = SprayScene(cfg, seed=3)
    out = sc.run()
    f = out["continuous"]
    n = sc.feed.n_batch
    assert f["copies"] == math.ceil(0.1 / f["batch_kg"] - 1e-9) and len(sc.r) == f["copies"] * n
    assert f["fed_at_s"][0] == 0.0 and all(
        b - a >= f["feed_period_s"] - 1e-9 for a, b in zip(f["fed_at_s"], f["fed_at_s"][1:])
    )
    assert sc.inserted.all() and len(f["fed_at_s"]) == f["copies"]
    total = sc.mass.sum()
    parts = out["mass_stuck_kg"] + out["mass_rebound_kg"] + out["late_kg"] + out["in_nozzle_kg"]
    assert parts == pytest.approx(total, rel=1e-9)
    curve = f["rebound_curve"]
    assert curve and max(p["sprayed_kg"] for p in curve) <= total * (1 + 1e-9)
    assert f["layer_axis_mm"] == curve[-1]["layer_axis_mm"] > 0 and f["layer_mm"] > 0
    # the layer on the jet axis: the stuck mass within 50 mm of where the axis meets the wall over
    # that disc's area and the bulk density; a point recorded at the end state against numpy
    from taichi_shotcrete.shotcrete import measure
    from taichi_shotcrete.shotcrete.feed import CENTRAL_RADIUS_M

    snap = sc.sim.state.snapshot()
    stuck = measure.classify(sc, snap)["stuck"]
    sc.feed.record(sc, snap, stuck)
    x = snap["x"][: len(sc.mass)]
    r_axis = np.hypot(x[:, 1], x[:, 2])  # the wall square to the jet (angle 0): the axis is x
    disc = sc.feed.bulk_density * math.pi * CENTRAL_RADIUS_M**2
    want = sc.mass[stuck & (r_axis < CENTRAL_RADIUS_M)].sum() / disc
    assert sc.feed.curve[-1]["layer_axis_mm"] == pytest.approx(1e3 * want, rel=1e-9) and want > 0
    # the height over that disc: the 95th percentile of the stuck particles' outer surfaces; the
    # solid fraction: their volume over the disc's area times it
    on = stuck & (r_axis < CENTRAL_RADIUS_M)
    top = np.percentile(sc.geometry.wall_distance(x[on]) + snap["r"][on], 95)
    vol = (4 / 3 * math.pi * snap["r"][on] ** 3).sum()
    assert sc.feed.curve[-1]["height_axis_mm"] == pytest.approx(1e3 * top, rel=1e-9) and top > 0
    frac = vol / (math.pi * CENTRAL_RADIUS_M**2 * top)
    assert sc.feed.curve[-1]["solid_fraction_axis"] == pytest.approx(frac, rel=1e-9) and 0 < frac < 1
    # the most the wall held, and what of it fell off by the last point (a sloughing deposit)
    from taichi_shotcrete.shotcrete.feed import fell_off

    held = [p["stuck_kg"] for p in sc.feed.curve if p["sprayed_kg"] > 0]
    s = sc.feed.summary()
    assert s["peak_stuck_kg"] == max(held) > 0
    assert s["fell_off_kg"] == pytest.approx(max(held) - held[-1], abs=1e-12)
    assert not fell_off(s)  # this deposit stays
    sc.feed.curve.append(dict(sc.feed.curve[-1], time_s=sc.sim.time + 0.01, stuck_kg=0.2 * max(held)))
    s = sc.feed.summary()
    assert s["fell_off_kg"] == pytest.approx(0.8 * max(held)) and fell_off(s)
    assert s["peak_stuck_kg"] == max(held) and s["peak_stuck_s"] < sc.sim.time + 0.01
    # a run stored before these keys existed: the same figures from its curve
    from taichi_shotcrete.shotcrete.feed import deposit_loss

    assert deposit_loss({"rebound_curve": sc.feed.curve}) == deposit_loss(s) and fell_off(
        {"rebound_curve": sc.feed.curve}
    )


def test_continuous_spraying_with_a_sleeping_deposit():
    """sleep_speed_m_s > 0: the settled deposit sleeps while the layer grows; sleepers are at
    rest and part of the deposit; the books still balance.  Bad pairs of settings are named."""
    from taichi_shotcrete.shotcrete import measure
    from taichi_shotcrete.shotcrete.scene import SprayScene

    cfg = _tiny_continuous(sleep_speed_m_s="0.05")
    sc = SprayScene(cfg, seed=3)
    out = sc.run()
    asleep = sc.sim.asleep()
    assert out["asleep_at_end"] == asleep.sum() > 0
    snap = sc.sim.state.snapshot()
    assert np.all(snap["v"][asleep] == 0.0) and np.all(snap["w"][asleep] == 0.0)
    assert measure.classify(sc)["stuck"][asleep].all()
    parts = out["mass_stuck_kg"] + out["mass_rebound_kg"] + out["late_kg"] + out["in_nozzle_kg"]
    assert parts == pytest.approx(sc.mass.sum(), rel=1e-9)
    with pytest.raises(SettingError, match="sleep_speed_m_s.*deposit_local_damping"):
        preset("quick").with_settings({"sleep_speed_m_s": "0.05", "deposit_local_damping": "0"})
    with pytest.raises(SettingError, match="wake_speed_m_s"):
        preset("quick").with_settings({"sleep_speed_m_s": "0.05", "wake_speed_m_s": "0"})


def test_the_growing_deposit_is_damped_during_the_feed_without_sleeping_too():
    """feed_deposit_damping (on): the deposit damping is set while the feed lasts whether or not
    the deposit sleeps; off, without sleeping, not until the feed is done (the rule before it).
    The store key holds the setting only where it changes a run."""
    from taichi_shotcrete.shotcrete.scene import SprayScene
    from taichi_shotcrete.shotcrete.store_keys import key_settings

    def damped_in_feed(**changes):
        sc = SprayScene(_tiny_continuous(**changes), seed=3)
        seen = []
        real = sc._damp_deposit

        def damp(stuck, x=None, snap=None):
            real(stuck, x, snap)
            if not sc.feed.done:
                seen.append(int((sc.sim.state.alpha_p.to_numpy()[: len(stuck)] == 0.7).sum()))

        sc._damp_deposit = damp
        sc.run()
        return seen

    on = damped_in_feed()
    assert on and max(on) > 0  # damped particles before the feed ended
    assert damped_in_feed(feed_deposit_damping="false") == []
    cfg = _tiny_continuous()
    assert key_settings(cfg.as_dict())["feed_deposit_damping"] is True
    for other in ({"feed_deposit_damping": "false"}, {"sleep_speed_m_s": "0.05"}, {"spray_mode": "batch"}):
        assert "feed_deposit_damping" not in key_settings(cfg.with_settings(other).as_dict())


def test_sleep_waits_for_balance_and_audits_wake_every_sleeper():
    """sleep_force_ratio: a calm deposit particle sleeps only while its last step's unbalanced
    force is below that share of its weight (here some calm ones are refused: still sagging);
    sleep_audit_every: at every that many stuck checks every sleeper wakes and none is put to
    sleep.  Both do nothing while sleeping is off, as wake_speed_m_s."""
    from taichi_shotcrete.shotcrete.scene import CHUNK, GRAVITY_M_S2, STUCK_EVERY, SprayScene

    sc = SprayScene(_tiny_continuous(sleep_speed_m_s="0.05", sleep_force_ratio="0.5"), seed=3)
    sim = sc.sim
    slept, refused = [], []
    real_sleep = sim.put_to_sleep

    def put_to_sleep(idx):
        f = np.linalg.norm(sim.state.f_last.to_numpy()[idx], axis=1)
        slept.append(f / (sc.mass[idx] * GRAVITY_M_S2))
        return real_sleep(idx)

    real_deposit = sc._sleep_deposit

    def sleep_deposit(on, snap):  # the calm particles by speed alone, to count the refused
        n = len(on)
        v = np.linalg.norm(snap["v"][:n], axis=1)
        w = np.linalg.norm(snap["w"][:n], axis=1) * snap["r"][:n]
        calm = on & (v < 0.05) & (w < 0.05)
        f = np.linalg.norm(sim.state.f_last.to_numpy()[:n], axis=1)
        refused.append(int((calm & (f >= 0.5 * sc.mass[:n] * GRAVITY_M_S2)).sum()))
        return real_deposit(on, snap)

    sim.put_to_sleep, sc._sleep_deposit = put_to_sleep, sleep_deposit
    sc.run()
    ratios = np.concatenate(slept)
    assert len(ratios) > 0 and ratios.max() < 0.5 and sum(refused) > 0
    # the audit: every second check (4000 steps) all wake and none sleeps
    sc = SprayScene(_tiny_continuous(sleep_speed_m_s="0.05", sleep_audit_every="2"), seed=3)
    sim = sc.sim
    events = []
    real_sleep, real_wake = sim.put_to_sleep, sim.wake_all
    sim.put_to_sleep = lambda idx: events.append(("sleep", sim.steps)) or real_sleep(idx)
    sim.wake_all = lambda: events.append(("wake", sim.steps)) or real_wake()
    sc.run()
    period = 2 * STUCK_EVERY * CHUNK
    wakes = [t for e, t in events if e == "wake"]
    assert wakes and all(t % period == 0 for t in wakes)
    assert all(t % period != 0 for e, t in events if e == "sleep") and any(e == "sleep" for e, _ in events)
    for key, bad in (("sleep_force_ratio", "-0.1"), ("sleep_audit_every", "1001")):
        with pytest.raises(SettingError, match=key):
            preset("quick").with_settings({key: bad})


def _spray_with_a_held_stone(where, **changes):
    """A tiny continuous spray of 5 mm mix (0.05 kg, weak bonds) with the first batch's first stone
    fixed at rest on the axis at x = ``where(geometry)``: (scene, the stone's index, the run's figures)."""
    from taichi_shotcrete.shotcrete.scene import SprayScene

    cfg = _tiny_continuous(aggregate_mm="5", spray_mass_kg="0.05", bond_strength_scale="1", **changes)
    sc = SprayScene(cfg, seed=3)
    sc.relax()
    sc.launch()
    j = int(np.argmax(sc.phase[: sc.feed.n_batch] == 1))
    x = sc.sim.state.x.to_numpy()
    x[j] = (where(sc.geometry), 0.0, 0.0)
    sc.sim.state.x.from_numpy(x)
    v = sc.sim.state.v.to_numpy()
    v[j] = 0.0
    sc.sim.state.v.from_numpy(v)
    sc.sim.fix([j])
    return sc, j, sc.run()


@pytest.mark.parametrize("clear", ["0", "0.05"])
def test_a_jammed_stone_does_not_stop_the_feed(clear):
    """A particle held in the pipe would stop every later copy (the stretch never empties);
    with feed_clear_fraction > 0 it is taken out, counted as never sprayed, and the feed goes
    on; with 0 the feed waits for good."""
    from taichi_shotcrete.shotcrete import measure

    # one stone of the first batch, held in the pipe
    sc, j, out = _spray_with_a_held_stone(
        lambda g: g.x_pipe + 0.01, max_time_s="0.06", feed_clear_fraction=clear
    )
    f = out["continuous"]
    assert f["copies"] >= 2 and sc.mass[j] < 0.05 * f["batch_kg"]
    if clear == "0":
        assert len(f["fed_at_s"]) == 1 and f["cleared_kg"] == 0.0
    else:
        assert len(f["fed_at_s"]) == f["copies"]
        assert f["cleared_kg"] == pytest.approx(sc.mass[j], rel=1e-9) and sc.feed.cleared[j]
        assert measure.classify(sc)["in_nozzle"][j]
    parts = out["mass_stuck_kg"] + out["mass_rebound_kg"] + out["late_kg"] + out["in_nozzle_kg"]
    assert parts == pytest.approx(sc.mass.sum(), rel=1e-9)


@pytest.mark.parametrize("wait", ["pipe", "nozzle"])
def test_feed_wait_says_which_stretch_a_copy_waits_for(wait):
    """A stone held in the cone: a copy waits for the pipe only (feed_wait = pipe: it enters and
    meets the stone in the cone) or for the whole nozzle (nozzle: with feed_clear_fraction 0 it
    waits for good)."""
    half_way_down_the_cone = lambda g: g.x_cone + 0.5 * g.cone_len
    _, _, out = _spray_with_a_held_stone(
        half_way_down_the_cone, max_time_s="0.04", feed_clear_fraction="0", feed_wait=wait
    )
    f = out["continuous"]
    assert f["copies"] >= 2 and f["cleared_kg"] == 0.0
    if wait == "pipe":
        assert len(f["fed_at_s"]) == f["copies"]
    else:
        assert len(f["fed_at_s"]) == 1 and f["delays"] > 0
    with pytest.raises(SettingError, match="feed_wait"):
        preset("quick").with_settings({"feed_wait": "cone"})


def test_progress_log_reports_the_run_as_it_goes():
    """A log due at every chunk: simulated time and steps grow chunk by chunk, the copies fed
    count up to all of them, and the last line (written after the last chunk) gives the steps
    and the stuck mass the run reports."""
    from taichi_shotcrete.shotcrete.progress import ProgressLog
    from taichi_shotcrete.shotcrete.scene import CHUNK, SprayScene

    lines = []
    log = ProgressLog("seed 3 (tiny)", every_s=0.0, write=lines.append)
    sc = SprayScene(_tiny_continuous(), seed=3)
    out = sc.run(log=log)
    pat = re.compile(
        r"  seed 3 \(tiny\): ([\d.]+)/0\.120 s simulated, ([\d,]+) steps, fed (\d+)/(\d+); sprayed "
        r"([\d.]+) kg, stuck ([\d.]+) kg, rebound so far ([\d.]+|nan) %"
    )
    rows = [pat.match(s) for s in lines]
    assert lines and all(rows), lines[:3]
    t = [float(m[1]) for m in rows]
    steps = [int(m[2].replace(",", "")) for m in rows]
    assert steps == [CHUNK * (k + 1) for k in range(len(steps))]
    assert all(b >= a for a, b in zip(t, t[1:])) and t[-1] == pytest.approx(out["simulated_s"], abs=6e-4)
    fed = [int(m[3]) for m in rows]
    assert fed == sorted(fed) and fed[-1] == int(rows[-1][4]) == out["continuous"]["copies"]
    assert steps[-1] == out["steps"]
    assert float(rows[-1][6]) == pytest.approx(out["mass_stuck_kg"], abs=6e-4)
    assert re.search(r"; \d+ (s|min) spraying, at most \d+ (s|min) left$", lines[-1]), lines[-1]


@pytest.mark.parametrize("mode", ["batch", "continuous"])
def test_the_seeds_of_a_setting_share_one_capacity(mode):
    """A setting's seeds pack different particle counts, yet get one capacity that holds each of
    them: the field shapes, and the kernels compiled into Taichi's offline cache, are shared (a
    capacity per seed compiled each run anew)."""
    from taichi_shotcrete.shotcrete.scene import SprayScene

    cfg = preset("quick").with_settings({"spray_mode": mode, "spray_mass_kg": 0.3})
    scenes = [SprayScene(cfg, seed) for seed in range(1, 4)]
    counts = {len(sc.r) for sc in scenes}
    caps = {sc.sim.state.capacity for sc in scenes}
    assert len(counts) > 1 and len(caps) == 1  # different packings, one capacity
    assert caps.pop() >= max(len(sc.r) * (sc.feed.copies if sc.feed is not None else 1) for sc in scenes)
