"""Closing the loop with measured data: the candidate effects, calibration (design,
surrogate, fit), residual analysis, ranking, the loop, detection power, the synthetic proof."""
