"""The single-impact bed experiment (``shotcrete impact``): P(rebound | d, v, h).

One stone of diameter d (or a mortar ball) is shot at speed v, normal to the wall, onto a fresh
bed of thickness h made from the run's mix, and is counted as rebounded or kept; many trials
give the probability with its 95 % interval.  It is the cheap check of the cushion mechanism:
the probability should fall with the bed's thickness and rise with the stone's size and speed.

The bed.  Mortar and aggregate are drawn as the spray's grading draws them (``mix.grading``),
from the run's mix (``bed_mix = "run"``, the default) or from the stone's own mix
(``bed_mix = "own"``: a 5 mm stone lands on a bed of the 5 mm mix, as it does in a field group of
that class; a mortar ball on the run's mix),
for a square patch of side ``BED_SIDE`` x the projectile's diameter (at least 80 mm) and h deep at
the batch's porosity, placed at random at half solids (``BED_PLACE_SOLID_FRACTION``) against the
wall, and settled onto it under a push of
``PUSH_G`` g towards the wall with Table 4's local damping, velocities zeroed every 25 cycles.
Then its touching pairs and its contacts with the wall that Table 6 bonds are bonded (a fresh,
cohesive layer; PFC's ``bond gap``), the push is removed and the state kept.  The bed is the
scene's deposit: the particles joined to the wall through intact bonds are *anchored* (so that
``bond_formation = impact``, which bonds only to the wall or to anchored pieces, bonds a stone
to the bed), and the bed carries the scene's ``deposit_local_damping`` (the projectile none:
the scene damps a particle only after ``deposit_damping_delay_s`` stuck).  A bed of 0 mm is
the bare wall.

A trial.  The bed's state is restored, the projectile placed two diameters in front of the bed's
surface at a random point of the patch's central half, and launched.  The contact table is the
spray stage's (``contacts.py``), so the bonds' bounds and formation rule are the run's settings.
The projectile has *rebounded* once it moves away from the wall faster than 0.5 m/s with its
near side in front of the bed's surface and nothing holds it (no intact bond, no contact: a stone
caught on a long bond swings out and back); it is *kept* once it is slower than 0.05 m/s at three
checks running (every 100 steps); a trial that decides neither within the trial's time (30 ms,
``trial_s``; ``--trial-ms``) counts as kept and is reported (``undecided``).  A rebounded
projectile's normal and total speed as it leaves, over its impact speed, are the cushion's
effective restitution (``exit_normal_ratio``, ``exit_speed_ratio``: medians over the rebounds),
to compare with the one pair's restitution that ``shotcrete bonds`` assumes in its capture
margins.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from .. import runtime
from ..effects import Gravity
from ..errors import SettingError
from ..simulation import Simulation
from ..walls import Plane
from .contacts import scene_contact_table
from .mix import grading
from .settings import SprayConfig

BED_SIDE = 5.0  # patch side over the projectile's diameter
MIN_SIDE_M = 0.08
PUSH_G = 20.0  # the settling push towards the wall [g]
SETTLE_S = 0.05  # simulated time of the settling under the push
#: the bed's solids fraction as placed, before settling.  Not the scene's place_solid_fraction,
#: which dilutes the jet in the pipe: at its 0.1 (--params impact-bonds) a bed placed five times
#: deeper had not settled in SETTLE_S (20 and 40 mm beds measured 153 and 305 mm, 2026-12-24)
BED_PLACE_SOLID_FRACTION = 0.5
CHECK_STEPS = 100
TRIAL_TIME_S = 0.03
BED_MIXES = ("run", "own")


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson's 95 % interval of a binomial share k / n."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (0.0 if k == 0 else max(0.0, c - h)), (1.0 if k == n else min(1.0, c + h))


class Bed:
    """A bed of thickness ``bed_mm`` for projectiles of diameter ``d_mm`` (module docstring)."""

    def __init__(self, cfg: SprayConfig, d_mm: float, bed_mm: float, seed: int) -> None:
        self.cfg = cfg
        self.d = d_mm / 1e3
        self.h = bed_mm / 1e3
        self.side = max(MIN_SIDE_M, BED_SIDE * self.d)
        rng = np.random.default_rng([seed, 11])
        c = cfg
        r, phase = grading(c, self.side**2 * self.h, rng) if self.h > 0 else (np.zeros(0), np.zeros(0, int))
        self.n_bed = len(r)
        self.anchored = 0  # bed particles joined to the wall through intact bonds (_settle)
        self.exit = None  # the last rebound's (normal, total) exit speed over the impact speed
        self.wall_x = 0.0
        r_proj = self.d / 2
        rmin = min(c.mortar_radius_mm[0] / 1e3, c.aggregate_range_mm[0] / 2e3, r_proj)
        rmax = max(c.mortar_radius_mm[1] / 1e3, c.aggregate_range_mm[1] / 2e3, r_proj)
        span = self.side / 2 + 0.02
        lo = (-(self.h + 4 * self.d + 0.05), -span, -span)
        hi = (0.01, span, span)
        self.sim = Simulation(
            scene_contact_table(c, "relax"),
            (lo, hi),
            capacity=self.n_bed + 1,
            radius_range=(rmin, rmax),
            max_neighbors=48,
            max_walls=1,
            max_bonds=40,
            dt_safety=c.dt_safety,
        )
        n = np.array([-1.0, 0.0, 0.0])  # the wall at x = 0, the bed and the jet at x < 0
        self.sim.add_wall(Plane((0.0, 0, 0), tuple(n), "wall", display_size=self.side))
        self.push = Gravity((0, 0, 0))
        self.sim.add_force(self.push)
        if self.n_bed:
            # placed at half solids over the depth the solids then fill, whatever the jet's dilution
            depth = (4.0 / 3.0 * math.pi * r**3).sum() / (BED_PLACE_SOLID_FRACTION * self.side**2)
            x = np.stack(
                [
                    -rng.uniform(r, np.maximum(depth - r, r)),
                    rng.uniform(-1, 1, len(r)) * (self.side / 2 - r),
                    rng.uniform(-1, 1, len(r)) * (self.side / 2 - r),
                ],
                axis=1,
            )
            for ph, name in enumerate(("mortar", "aggregate")):
                sel = phase == ph
                if sel.any():
                    self.sim.add_particles(x[sel], r[sel], name)
            self._settle()
        else:  # the projectile's slot, present for the time step and then put away
            self.sim.add_particles([[-2 * self.d - r_proj, 0, 0]], r_proj, "aggregate")
        self.sim.prepare()
        if not self.n_bed:
            self.sim.state.active.from_numpy(np.zeros(self.sim.state.capacity, dtype=np.int32))
            self.sim.state.count = 0
            self.sim.state.n_used[None] = 0
        self.sim.set_materials(scene_contact_table(c, "spray"))
        self.surface_x = self._surface()
        from ..output.checkpoint import fields

        self.saved = {k: f.to_numpy() for k, f in fields(self.sim).items()}
        self.saved_count, self.saved_time = self.sim.state.count, self.sim.time

    def _settle(self) -> None:
        """The spray's relaxation (overlaps out, velocities zeroed every ``relax_zero_every``
        cycles, at half the time step), then ``SETTLE_S`` under the push with local damping."""
        sim = self.sim
        sim.prepare()
        dt_run = float(sim.dt[None])
        sim.set_dt(0.5 * sim.critical_dt()[0])
        done = 0
        while done < self.cfg.relax_cycles:
            k = min(self.cfg.relax_zero_every, self.cfg.relax_cycles - done)
            sim.step(k)
            sim.state.v.fill(0)
            sim.state.w.fill(0)
            done += k
        sim.set_dt(dt_run)
        self.push.set((PUSH_G * 9.81, 0.0, 0.0))  # towards the wall (+x)
        sim.run(until=sim.time + SETTLE_S)
        self.push.set((0.0, 0.0, 0.0))
        sim.state.v.fill(0)
        sim.state.w.fill(0)
        flag = np.zeros(sim.state.capacity, dtype=np.int32)
        flag[: self.n_bed] = 1
        sim.state.bondable.from_numpy(flag)
        self.bonds = sim.install_bonds(-math.inf, 0.05 * float(sim.state.r.to_numpy()[: self.n_bed].min()))
        # the bed is deposit: joined to the wall through its bonds (so that under
        # ``bond_formation = impact``, which bonds only to the wall or to anchored pieces, a
        # stone may bond to it), and damped as the scene damps its deposit
        self.anchored = sim.bond_store.refresh_anchored(self.n_bed)
        alpha = np.full(sim.state.capacity, -1.0)
        if self.cfg.deposit_local_damping > 0:
            alpha[: self.n_bed] = self.cfg.deposit_local_damping
        sim.state.alpha_p.from_numpy(alpha.astype(runtime.np_real()))
        sim.time, sim.steps = 0.0, 0

    def _surface(self) -> float:
        """x of the bed's free surface: the lowest particle front in the patch's central half."""
        if not self.n_bed:
            return 0.0
        s = self.sim.state.snapshot()
        x, r = s["x"][: self.n_bed], s["r"][: self.n_bed]
        central = (np.abs(x[:, 1]) < self.side / 4) & (np.abs(x[:, 2]) < self.side / 4)
        return float(np.quantile((x[:, 0] - r)[central], 0.05)) if central.any() else 0.0

    def restore(self) -> None:
        from ..output.checkpoint import fields

        for k, f in fields(self.sim).items():
            f.from_numpy(self.saved[k])
        self.sim.state.count = self.saved_count
        self.sim.state.n_used[None] = self.saved_count
        self.sim.time = self.saved_time

    def _held(self, i: int) -> bool:
        """Does an intact bond or an overlapping contact still hold particle ``i``?  (A stone
        caught on a long bond swings out and back: leaving is not rebounding while held.)"""
        b = self.sim.bonds()
        intact = b["state"] == 1
        if ((b["owner"] == i) | (b["partner"] == i))[intact].any():
            return True
        s = self.sim.state.snapshot()
        x, r, act = s["x"], s["r"], s["active"] != 0
        d = np.linalg.norm(x[act] - x[i], axis=1) - r[act] - r[i]
        others = np.flatnonzero(act) != i
        return bool((d[others] < 0).any() or -x[i, 0] < r[i])

    def shoot(
        self, speed: float, rng: np.random.Generator, mortar: bool = False, trial_s: float = TRIAL_TIME_S
    ) -> str:
        """One trial (module docstring): ``rebound``, ``kept`` or ``undecided``."""
        self.restore()
        sim = self.sim
        r = (
            (0.5 * (self.cfg.mortar_radius_mm[0] + self.cfg.mortar_radius_mm[1]) / 1e3)
            if mortar
            else self.d / 2
        )
        yz = rng.uniform(-self.side / 4, self.side / 4, 2)
        x0 = self.surface_x - 2 * self.d - r
        i = self.n_bed
        st = sim.state
        arr = {k: getattr(st, k).to_numpy() for k in ("x", "v", "w", "r", "m", "inertia", "mat", "active")}
        mat = sim.materials.index("mortar" if mortar else "aggregate")
        rho = sim.materials.materials[mat].density
        m = rho * 4.0 / 3.0 * math.pi * r**3
        arr["x"][i] = (x0, *yz)
        arr["v"][i] = (speed, 0.0, 0.0)
        arr["w"][i] = 0.0
        arr["r"][i], arr["m"][i], arr["inertia"][i], arr["mat"][i], arr["active"][i] = (
            r,
            m,
            0.4 * m * r * r,
            mat,
            1,
        )
        for k, a in arr.items():
            getattr(st, k).from_numpy(a)
        for name, value in (("bondable", 1), ("alpha_p", -1.0), ("anchored", 0), ("fixed", 0)):
            a = getattr(st, name).to_numpy()
            a[i] = value
            getattr(st, name).from_numpy(a)
        st.count = i + 1
        st.n_used[None] = i + 1
        sim.rebuild[None] = 1
        slow = 0
        self.exit = None
        while sim.time < trial_s:
            sim.step(CHECK_STEPS)
            if st.active[i] == 0:
                return "rebound"
            v = st.v[i].to_numpy()
            x = st.x[i].to_numpy()
            if v[0] < -0.5 and x[0] + r < self.surface_x and not self._held(i):
                self.exit = (-float(v[0]) / speed, float(np.linalg.norm(v)) / speed)
                return "rebound"
            slow = slow + 1 if np.linalg.norm(v) < 0.05 else 0
            if slow >= 3:
                return "kept"
        return "undecided"


def bed_config(cfg: SprayConfig, d_mm: float, bed_mix: str = "run") -> SprayConfig:
    """The settings the bed of a ``d_mm`` projectile is made from: the run's (``run``), or the
    run's with the stone's own aggregate class (``own``; a mortar ball, d 0, keeps the run's)."""
    if bed_mix not in BED_MIXES:
        raise SettingError("--bed-mix", bed_mix, " or ".join(BED_MIXES))
    if bed_mix == "run" or d_mm == 0:
        return cfg
    return cfg.with_settings({"aggregate_mm": f"{d_mm:g}"})


def run_impacts(
    cfg: SprayConfig,
    sizes_mm,
    speeds,
    beds_mm,
    trials: int,
    out_dir,
    seed: int = 1,
    log=print,
    bed_mix: str = "run",
    trial_s: float = TRIAL_TIME_S,
) -> list:
    """Every (d, v, h) of the lists, ``trials`` shots each; writes ``out_dir``/impact.csv,
    impact.json and impact.png, returns the rows.  A size of 0 is a mortar ball; ``bed_mix``
    (``run`` or ``own``) is the mix the beds are made from (``bed_config``); ``trial_s`` [s] the most
    a trial runs before it counts as undecided."""
    bed_config(cfg, 0.0, bed_mix)  # the choice checked before any work
    if not (0.005 <= trial_s <= 1.0):
        raise SettingError("--trial-ms", 1e3 * trial_s, "5 .. 1000 ms")
    if trials < 1:
        raise SettingError("--trials", trials, "an integer >= 1")
    for h in beds_mm:
        if not (0 <= h <= 200):
            raise SettingError("--bed-mm", h, "0 .. 200 mm")
    for d in sizes_mm:
        if not (d == 0 or 2 <= d <= 50):
            raise SettingError("--aggregate-mm", d, "0 (a mortar ball) or 2 .. 50 mm")
    for v in speeds:
        if not (0 < v <= 100):
            raise SettingError("--speed", v, "0 .. 100 m/s")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for d in sizes_mm:
        mortar = d == 0
        d_eff = 2 * 0.5 * (cfg.mortar_radius_mm[0] + cfg.mortar_radius_mm[1]) if mortar else d
        bcfg = bed_config(cfg, d, bed_mix)
        for h in beds_mm:
            bed = Bed(bcfg, d_eff, h, seed)
            for v in speeds:
                rng = np.random.default_rng([seed, int(1000 * d), int(10 * h), int(100 * v)])
                res, exits = [], []
                for _ in range(trials):
                    res.append(bed.shoot(v, rng, mortar, trial_s))
                    if bed.exit is not None:
                        exits.append(bed.exit)
                k = res.count("rebound")
                lo, hi = wilson(k, trials)
                row = {
                    "projectile": "mortar ball" if mortar else f"{d:g} mm stone",
                    "d_mm": d_eff,
                    "speed_m_s": v,
                    "bed_mm": h,
                    "bed_aggregate_mm": bcfg.aggregate_mm,
                    "bed_measured_mm": -1e3 * bed.surface_x,
                    "bed_particles": bed.n_bed,
                    "bed_anchored": bed.anchored,
                    "trials": trials,
                    "rebounds": k,
                    "undecided": res.count("undecided"),
                    "trial_ms": 1e3 * trial_s,
                    "p_rebound": k / trials,
                    "p_lo": lo,
                    "p_hi": hi,
                    # the rebounded projectiles' normal and total speed as they leave, over the
                    # impact speed (medians; empty when none left with its velocity known)
                    "exit_normal_ratio": float(np.median([e[0] for e in exits])) if exits else None,
                    "exit_speed_ratio": float(np.median([e[1] for e in exits])) if exits else None,
                }
                rows.append(row)
                _write_rows(rows, cfg, out)  # after every row: a run stopped half way keeps its rows
                log(
                    f"  impact: {row['projectile']} at {v:g} m/s on {h:g} mm: P(rebound) {k}/{trials} = "
                    f"{k / trials:.2f} [{lo:.2f}, {hi:.2f}]"
                )
    plot_impacts(rows, out / "impact.png")
    return rows


def _write_rows(rows: list, cfg: SprayConfig, out: Path) -> None:
    with open(out / "impact.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    (out / "impact.json").write_text(
        json.dumps({"rows": rows, "settings": cfg.as_dict()}, indent=1, default=float)
    )


def plot_impacts(rows: list, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    groups = _groups(rows)
    for k, ((proj, v), grp) in enumerate(groups.items()):
        # a small sideways shift per series, so that series at the same P do not hide each other
        shift = 0.4 * (k - 0.5 * (len(groups) - 1))
        h = [r["bed_mm"] + shift for r in grp]
        p = np.array([r["p_rebound"] for r in grp])
        err = np.array([[r["p_rebound"] - r["p_lo"] for r in grp], [r["p_hi"] - r["p_rebound"] for r in grp]])
        err = np.maximum(err, 0.0)  # rounding
        ax.errorbar(h, p, yerr=err, marker="o", capsize=3, label=f"{proj}, {v:g} m/s")
    ax.set_xlabel("bed thickness [mm] (series shifted by 0.4 mm from each other)")
    ax.set_ylabel("P(rebound), 95 % interval")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _groups(rows: list) -> dict:
    out: dict = {}
    for r in rows:
        out.setdefault((r["projectile"], r["speed_m_s"]), []).append(r)
    return out


def impact_markdown(rows: list) -> str:
    L = [
        "| projectile | speed m/s | bed mm (measured) | bed mix mm | bed particles | trials | rebounds "
        "| P(rebound) | 95 % interval | undecided | exit speed / impact speed: normal, total |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        en, et = r.get("exit_normal_ratio"), r.get("exit_speed_ratio")
        ex = "-" if en is None else f"{en:.3f}, {et:.3f}"
        L.append(
            f"| {r['projectile']} | {r['speed_m_s']:g} | {r['bed_mm']:g} ({r['bed_measured_mm']:.0f}) | "
            f"{r.get('bed_aggregate_mm', '-')} | {r['bed_particles']} | {r['trials']} | {r['rebounds']} | "
            f"{r['p_rebound']:.2f} | "
            f"[{r['p_lo']:.2f}, {r['p_hi']:.2f}] | {r['undecided']} | {ex} |"
        )
    return "\n".join(L) + "\n"


__all__ = ["BED_MIXES", "Bed", "bed_config", "run_impacts", "wilson"]
