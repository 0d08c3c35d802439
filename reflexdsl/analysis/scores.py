"""The paper's gait measures (§4.1) as plain functions of arrays.

- `band_violation_error`: e = mean_k ([y_min - y]_+ + [y - y_max]_+) / max(0.01, y_max - y_min)
- `reference_score`: S = 100 clip(1 - e, 0, 1)  (SCONE Studio's GaitPlot fit %, exactly)
- `waveform_difference`: D_y = RMS over samples of (mean left - mean right)
- `coefficient_of_variation`: CV = 100 sigma / mu, sigma the population standard deviation
- `rms`: the residual-action magnitude A_i = sqrt(mean_t a_i(t)^2)
"""

from __future__ import annotations

import numpy as np

MIN_BAND_WIDTH = 0.01  # the paper's and SCONE's floor on y_max - y_min


def band_violation_error(profile: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    profile, lower, upper = (np.asarray(a, dtype=float) for a in (profile, lower, upper))
    violation = np.maximum(lower - profile, 0.0) + np.maximum(profile - upper, 0.0)
    return float(np.mean(violation / np.maximum(MIN_BAND_WIDTH, upper - lower)))


def reference_score(profile: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    """100 when the profile stays inside [lower, upper] everywhere; 0 when it is a band width out on average."""
    return 100.0 * float(np.clip(1.0 - band_violation_error(profile, lower, upper), 0.0, 1.0))


def waveform_difference(left_mean: np.ndarray, right_mean: np.ndarray) -> float:
    difference = np.asarray(left_mean, dtype=float) - np.asarray(right_mean, dtype=float)
    return float(np.sqrt(np.mean(difference**2)))


def coefficient_of_variation(values: np.ndarray) -> float:
    """100 sigma/mu in percent. sigma divides by n (the spread of the analysed cycles themselves)."""
    values = np.asarray(values, dtype=float)
    return float(100.0 * np.std(values) / np.mean(values))


def rms(values: np.ndarray) -> float:
    values = np.asarray(values, dtype=float)
    return float(np.sqrt(np.mean(values**2)))
