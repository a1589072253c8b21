"""The Gaussian-process emulator that carries the seed noise (``calibration/emulator.py``; issue 25
item 2): against a closed form with known noise, where an interpolating spline follows the noise."""

import numpy as np
import pytest

from taichi_shotcrete.calibration.emulator import GPSurrogate, check_emulator
from taichi_shotcrete.calibration.surrogate import Param, Surrogate, design_points
from taichi_shotcrete.errors import SettingError


def truth(U):
    return 40.0 * np.exp(-2.5 * U[:, 0]) + 3.0 * U[:, 1]  # steep in one parameter, flat in the other


def test_the_gp_averages_the_seed_noise_the_spline_follows():
    """16 Sobol points, 3 seeds each of sd 3 (the mean's sd 1.73): over 12 independent draws the GP
    with the measured seed variance is nearer the truth than the spline (RMS over the box; on
    average by more than 10 %, and in 9 of the 12 draws at least), its
    noise is the measured variance of a mean (3 on average), and its 95 % band of the mean holds
    the truth at most points of the box."""
    U = design_points([Param("a", 1, 2), Param("b", 1, 2)], 16, seed=0)
    T = np.random.default_rng(9).random((300, 2))
    gp_err, rbf_err, noise, cover = [], [], [], []
    for k in range(12):
        runs = truth(U)[:, None] + np.random.default_rng(k).normal(0, 3.0, (16, 3))
        y = runs.mean(axis=1)
        gp = GPSurrogate(U, y, (0.0, 100.0), runs=runs)
        rbf = Surrogate(U, y, (0.0, 100.0))
        gp_err.append(np.sqrt(np.mean((gp(T) - truth(T)) ** 2)))
        rbf_err.append(np.sqrt(np.mean((rbf(T) - truth(T)) ** 2)))
        noise.append(np.mean(gp.noise_var))
        cover.append(np.mean(np.abs(gp(T) - truth(T)) < 1.96 * gp.sd(T)))
        assert np.isfinite(gp.cv_rmse) and gp.cv_rmse > 0
    assert np.mean(gp_err) < 0.9 * np.mean(rbf_err), (np.mean(gp_err), np.mean(rbf_err))
    assert sum(g < r for g, r in zip(gp_err, rbf_err)) >= 9  # in most draws, not on average only
    assert np.mean(noise) == pytest.approx(3.0, rel=0.2)  # se of 12 x 16 one-sample variances ~ 7 %
    assert np.median(cover) > 0.8
    assert "measured seed variance" in gp.noise_source


def test_one_seed_a_point_fits_a_noise_level_and_predictions_stay_in_range():
    U = design_points([Param("a", 1, 2), Param("b", 1, 2)], 12, seed=0)
    y = truth(U) + np.random.default_rng(1).normal(0, 1.0, 12)
    gp = GPSurrogate(U, y, (0.0, 30.0))
    assert "fitted" in gp.noise_source and gp.noise_var.shape == (12,)
    far = np.array([[0.0, 0.0], [1.0, 1.0]])
    assert np.all((gp(far) >= 0.0) & (gp(far) <= 30.0))  # clipped to what a run can measure
    assert np.all(gp.sd(far) >= 0.0)
    with pytest.raises(SettingError, match="points"):
        GPSurrogate(U[:3], y[:3])
    with pytest.raises(SettingError, match="--emulator"):
        check_emulator("kriging")
