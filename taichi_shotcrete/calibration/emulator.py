"""An emulator that knows the noise (issue 25, item 2): a Gaussian process per group and output
over the calibration's unit box (``calibrate --emulator gp``), beside the thin-plate RBF of
:mod:`.surrogate` (the default, ``rbf``).

A run's rebound and range scatter over seeds (at the default preset several pp for a 15 mm
mix), so a design value is the truth plus noise.  An interpolating spline goes through every
noisy value; the GP here treats each value as f(u) + e with e ~ N(0, v_i):

* the kernel is a constant times an anisotropic Matern 5/2 (one length per parameter: a
  rebound that falls over the bond strength's decade and hardly moves with friction is smooth
  along one axis only; Rasmussen & Williams 2006, ch. 4), fitted by maximum marginal likelihood
  with scikit-learn's optimiser, on the standardised values;
* the noise v_i is the **measured seed variance** where the design has two or more seeds at a
  point: each point's sample variance shrunk half-way to the mean over the points (one degree of
  freedom a point is little), over the seeds averaged (a heteroscedastic nugget, scikit-learn's
  ``alpha``); with one seed a point the noise is a level learned with the kernel (a white-noise
  term), said in ``noise_source``.

The emulator predicts its mean (clipped to what a run can measure, as the RBF is) and its
standard deviation of the mean, ``sd(u)``; ``cv_rmse`` is the leave-one-out error of the mean,
each point predicted by the GP fitted to the others with the full fit's kernel (the
hyperparameters are not re-optimised per fold), against the point's value."""

from __future__ import annotations

import math

import numpy as np

from ..errors import SettingError

EMULATORS = ("rbf", "gp")


class GPSurrogate:
    """Gaussian-process emulator of one output over the unit box (module docstring).

    ``y`` (points,) the design values (means over ``seeds``), ``runs`` optionally (points, seeds)
    the single runs they are the means of (their sample variances give the noise)."""

    def __init__(self, u, y, bounds=(-math.inf, math.inf), runs=None) -> None:
        from sklearn.gaussian_process import GaussianProcessRegressor
        from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

        u = np.atleast_2d(np.asarray(u, float))
        y = np.asarray(y, float)
        ok = np.isfinite(y)
        self.u, self.y = u[ok], y[ok]
        n, d = self.u.shape
        if n < d + 2:
            raise SettingError(
                "points", n, f"at least {d + 2} design points with results for {d} parameter(s)"
            )
        self.lo, self.hi = float(bounds[0]), float(bounds[1])
        self.mu = float(self.y.mean())
        self.scale = float(self.y.std()) or 1.0
        z = (self.y - self.mu) / self.scale
        kern = ConstantKernel(1.0, (1e-3, 1e3)) * Matern(
            length_scale=[0.5] * d, length_scale_bounds=(0.03, 30.0), nu=2.5
        )
        alpha = 1e-8
        self.noise_source = "a white-noise level fitted with the kernel (one seed a design point)"
        R = None if runs is None else np.asarray(runs, float)[ok]
        if R is not None and R.ndim == 2 and R.shape[1] >= 2:
            s2 = np.nanvar(R, axis=1, ddof=1)
            pooled = float(np.nanmean(s2))
            v = 0.5 * (s2 + pooled) / np.sum(np.isfinite(R), axis=1)
            alpha = np.maximum(v / self.scale**2, 1e-8)
            self.noise_source = (
                f"the measured seed variance ({R.shape[1]} seeds a point, shrunk to the pooled)"
            )
        else:
            kern = kern + WhiteKernel(1e-2, (1e-6, 1.0))
        self.noise_var = alpha * self.scale**2 if np.ndim(alpha) else None
        self.gp = GaussianProcessRegressor(
            kern, alpha=alpha, normalize_y=False, n_restarts_optimizer=4, random_state=0
        )
        import warnings

        from sklearn.exceptions import ConvergenceWarning

        with warnings.catch_warnings():  # a length at its bound 30 is an output flat in that parameter
            warnings.simplefilter("ignore", ConvergenceWarning)
            self.gp.fit(self.u, z)
        self.kernel = str(self.gp.kernel_)
        if self.noise_var is None:
            self.noise_var = np.full(n, float(self.gp.kernel_.k2.noise_level) * self.scale**2)
        # leave-one-out with the full fit's kernel: the mean's error at each design point
        err = []
        for k in range(n):
            m = np.arange(n) != k
            g = GaussianProcessRegressor(
                self.gp.kernel_,
                alpha=alpha[m] if np.ndim(alpha) else alpha,
                optimizer=None,
                normalize_y=False,
            )
            g.fit(self.u[m], z[m])
            pred = np.clip(self.mu + self.scale * g.predict(self.u[k : k + 1])[0], self.lo, self.hi)
            err.append(float(pred - self.y[k]))
        self.cv_rmse = float(math.sqrt(np.mean(np.square(err))))
        self.smoothing = float(np.mean(self.noise_var))  # the report's column: the noise variance

    def _latent(self, u):
        """Mean and sd of f (the noise left out) at ``u``, in the output's units: one evaluation
        of the kernel against the design serves both (the mean is K_s alpha, the variance
        k(u, u) - |L^-1 K_s|^2 with L the fit's Cholesky factor of K + noise)."""
        from scipy.linalg import solve_triangular
        from sklearn.gaussian_process.kernels import WhiteKernel

        U = np.atleast_2d(np.asarray(u, float))
        k = self.gp.kernel_
        base = k.k1 if hasattr(k, "k2") and isinstance(k.k2, WhiteKernel) else k
        K_s = base(U, self.u)
        mean = K_s @ self.gp.alpha_
        vv = solve_triangular(self.gp.L_, K_s.T, lower=True)
        var = np.maximum(base.diag(U) - (vv**2).sum(axis=0), 0.0)
        return self.mu + self.scale * mean, self.scale * np.sqrt(var)

    def __call__(self, u) -> np.ndarray:
        return np.clip(self._latent(u)[0], self.lo, self.hi)

    def sd(self, u) -> np.ndarray:
        """Standard deviation of the emulated mean at ``u`` (not of a run)."""
        return self._latent(u)[1]


def optimistic_point(surr: dict, groups: list[dict], d: int, weights=(1.0, 1.0), seed: int = 0):
    """Where a further design point is uncertain and promising (the GP's sequential design, one
    point a refine round beside the fit): the u of least *optimistic* misfit, each group's and
    output's error shrunk by twice the emulator's sd of the mean (the smallest error its 95 %
    band allows), scaled and weighted as the fit's objective; the expected misfit / 100 breaks
    the ties of a region where every band reaches the data.  Returns (u, that misfit)."""
    from scipy.optimize import differential_evolution

    from .surrogate import RANGE_SCALE_MM, REBOUND_SCALE_PP

    scale = {"rebound_pct": REBOUND_SCALE_PP, "spray_range_mm": RANGE_SCALE_MM}
    w = {"rebound_pct": weights[0], "spray_range_mm": weights[1]}

    def J(u):
        U = np.atleast_2d(np.asarray(u).T)
        tot = np.zeros(len(U))
        for g in groups:
            for key in ("rebound_pct", "spray_range_mm"):
                s = surr[(g["group"], key)]
                mean, sd = s._latent(U)
                e = np.abs(np.clip(mean, s.lo, s.hi) - g[key])
                tot += w[key] * (
                    (np.maximum(e - 2.0 * sd, 0.0) / scale[key]) ** 2 + 0.01 * (e / scale[key]) ** 2
                )
        return tot if np.ndim(u) == 2 else float(tot[0])

    res = differential_evolution(
        J, [(0.0, 1.0)] * d, seed=seed, tol=1e-8, maxiter=200, vectorized=True, updating="deferred"
    )
    return np.clip(res.x, 0, 1), float(J(res.x))


def check_emulator(name: str) -> str:
    if name not in EMULATORS:
        raise SettingError(
            "--emulator", name, " or ".join(EMULATORS) + " (the thin-plate RBF or the Gaussian process)"
        )
    return name


__all__ = ["EMULATORS", "GPSurrogate", "check_emulator", "optimistic_point"]
