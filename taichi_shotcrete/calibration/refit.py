"""What a refit of the loop (:mod:`.loop`, step 5) takes over from the calibration before it,
and how many new design points it adds."""

from __future__ import annotations


def refit_given_trials(rep: dict, cand) -> list[dict]:
    """The design points a refit with candidate ``cand`` takes over from the calibration
    ``rep``: its design trials and its fit, each with the candidate off (its ``off`` values,
    the settings' defaults).  Their runs are those the calibration made (its design runs,
    and its check runs for the seeds the design uses), so the store holds them."""
    off = {k: float(v) for k, v in cand.off.items() if k in cand.ranges}
    trials = [dict(t) for t in rep["design"]["trial_settings"]] + [dict(rep["fitted"])]
    return [t | off for t in trials]


def refit_points(points: int, n_settings: int, n_given: int) -> int:
    """New Sobol points of a refit that adds ``n_settings`` parameters: the base design's
    ``points`` plus 4 per added parameter, less the ``n_given`` points taken over, but at
    least 4 per added parameter (the given ones all lie on the face where the effect is off,
    so only the new ones resolve it)."""
    return max(4 * n_settings, points + 4 * n_settings - n_given)


__all__ = ["refit_given_trials", "refit_points"]
