"""The calibration's parameters, design and surrogates (steps 1-4 of :mod:`.calibrate`): a
calibrated setting with its bounds and scale, the Sobol design over their unit box, a smoothing
thin-plate RBF per group and output with its smoothing chosen by cross-validation, and the
weighted least-squares fit on the surrogates."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import SettingError
from ..shotcrete.settings import SprayConfig

RANGE_SCALE_MM = 10.0  # 10 mm of range weigh as much as 1 pp of rebound


REBOUND_SCALE_PP = 1.0


OUTPUT_BOUNDS = {"rebound_pct": (0.0, 100.0), "spray_range_mm": (0.0, math.inf)}  # what a run can measure


@dataclass(frozen=True)
class Param:
    """A calibrated scene setting with its bounds and the scale it is searched on."""

    name: str
    lo: float
    hi: float
    log: bool = True

    def to_unit(self, v: float) -> float:
        if self.log:
            return (math.log(v) - math.log(self.lo)) / (math.log(self.hi) - math.log(self.lo))
        return (v - self.lo) / (self.hi - self.lo)

    def from_unit(self, u: float) -> float:
        u = min(max(float(u), 0.0), 1.0)
        if self.log:
            return float(math.exp(math.log(self.lo) + u * (math.log(self.hi) - math.log(self.lo))))
        return float(self.lo + u * (self.hi - self.lo))


DEFAULT_PARAMS = (Param("bond_strength_scale", 3.0, 1000.0, True), Param("friction_scale", 0.3, 3.0, True))


def parse_param(text: str) -> Param:
    """``NAME=LO:HI`` or ``NAME=LO:HI:log|lin`` (log by default when LO > 0)."""
    if "=" not in text or text.count(":") not in (1, 2):
        raise SettingError("--param", text, "NAME=LO:HI[:log|lin], e.g. bond_strength_scale=3:1000:log")
    name, rng = text.split("=", 1)
    name = name.strip()
    parts = rng.split(":")
    try:
        lo, hi = float(parts[0]), float(parts[1])
    except ValueError:
        raise SettingError("--param", text, "numbers for LO and HI") from None
    scale = parts[2].strip() if len(parts) == 3 else ("log" if lo > 0 else "lin")
    if scale not in ("log", "lin"):
        raise SettingError("--param", text, "scale log or lin")
    fields = SprayConfig.__dataclass_fields__
    if name not in fields or not isinstance(getattr(SprayConfig(), name), float):
        from ..materials import did_you_mean

        floats = [k for k in fields if isinstance(getattr(SprayConfig(), k), float)]
        raise SettingError(
            "--param", name, "a numeric scene setting: " + ", ".join(floats), did_you_mean(name, floats)
        )
    if not (lo < hi) or (scale == "log" and lo <= 0):
        raise SettingError("--param", text, "LO < HI (and LO > 0 on a log scale)")
    SprayConfig().with_settings({name: lo}), SprayConfig().with_settings({name: hi})  # both ends valid
    return Param(name, lo, hi, scale == "log")


# --------------------------------------------------------------------------- surrogates
class Surrogate:
    """Smoothing thin-plate RBF over the unit box; smoothing picked by leave-one-out CV.

    ``bounds`` (lo, hi): the output's physical range; a prediction outside it (a spline
    extrapolating from few points) is clipped to it, in the fit and in the cross-validation."""

    def __init__(
        self, u: np.ndarray, y: np.ndarray, bounds: tuple[float, float] = (-math.inf, math.inf)
    ) -> None:
        from scipy.interpolate import RBFInterpolator

        self.u = np.atleast_2d(np.asarray(u, float))
        self.y = np.asarray(y, float)
        ok = np.isfinite(self.y)
        self.u, self.y = self.u[ok], self.y[ok]
        d = self.u.shape[1]
        n = len(self.y)
        self.lo, self.hi = float(bounds[0]), float(bounds[1])
        if n < d + 2:
            raise SettingError(
                "points", n, f"at least {d + 2} design points with results for {d} parameter(s)"
            )
        best = (math.inf, 0.0)
        for s in (0.0, 1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0):
            err = 0.0
            for k in range(n):
                m = np.arange(n) != k
                try:
                    f = RBFInterpolator(
                        self.u[m], self.y[m], kernel="thin_plate_spline", degree=1, smoothing=s
                    )
                    err += float((np.clip(f(self.u[k : k + 1])[0], self.lo, self.hi) - self.y[k]) ** 2)
                except Exception:
                    err = math.inf
                    break
            if err < best[0] - 1e-12:
                best = (err, s)
        self.smoothing = best[1]
        self.cv_rmse = math.sqrt(best[0] / n) if math.isfinite(best[0]) else math.nan
        self.f = RBFInterpolator(
            self.u, self.y, kernel="thin_plate_spline", degree=1, smoothing=self.smoothing
        )

    def __call__(self, u) -> np.ndarray:
        return np.clip(self.f(np.atleast_2d(u)), self.lo, self.hi)


def misfit_terms(err_rebound_pp, err_range_mm, weights=(1.0, 1.0)):
    """One group's two terms of the objective J (module docstring, step 4): its rebound and
    range errors, scaled, squared and weighted; works on arrays.  Kept apart so that J adds
    them in the order it always has (the fitted values, and with them the store keys of the
    check runs, stay the same to the last bit)."""
    wr, ws = weights
    return wr * (err_rebound_pp / REBOUND_SCALE_PP) ** 2, ws * (err_range_mm / RANGE_SCALE_MM) ** 2


def fit_params(surr: dict, groups: list[dict], use: list[int], d: int, weights=(1.0, 1.0), seed: int = 0):
    """Minimise J over the unit box on the surrogates of the groups ``use``."""
    from scipy.optimize import differential_evolution

    def J(u):  # u: (d,) or (d, S) for a whole population at once
        U = np.atleast_2d(np.asarray(u).T)  # (S, d)
        tot = np.zeros(len(U))
        for g in use:
            gid = groups[g]["group"]
            t_rb, t_sr = misfit_terms(
                surr[(gid, "rebound_pct")](U) - groups[g]["rebound_pct"],
                surr[(gid, "spray_range_mm")](U) - groups[g]["spray_range_mm"],
                weights,
            )
            tot += t_rb
            tot += t_sr
        return tot if np.ndim(u) == 2 else float(tot[0])

    res = differential_evolution(
        J,
        [(0.0, 1.0)] * d,
        seed=seed,
        tol=1e-8,
        polish=True,
        maxiter=300,
        vectorized=True,
        updating="deferred",
    )
    return np.clip(res.x, 0, 1), float(J(res.x))


# --------------------------------------------------------------------------- the calibration
def design_points(params, points: int, seed: int = 0) -> np.ndarray:
    from scipy.stats import qmc

    d = len(params)
    m = max(1, math.ceil(math.log2(max(points, 2))))
    u = qmc.Sobol(d, scramble=True, seed=seed).random_base2(m)[:points]
    return u
