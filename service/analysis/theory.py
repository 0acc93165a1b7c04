"""The paper's predictions for a deformable contact (eq. 35–39), and their measurement.

With x ≈ x_d (Assumption 1) and F_e = k_f (x − x_0), the normal force error obeys
(1 + k_p k_f) ė = −k_i k_f e + Ḟ_d: after a step it decays at k_i k_f / (1 + k_p k_f)
(eq. 37); during a ramp of slope Ḟ_d it settles at Ḟ_d / (k_i k_f) (eq. 39, final value).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from forceplan.service.analysis.telemetry import CycleTable


def predicted_decay_rate(kp: float, ki: float, kf: float) -> float:
    """Eq. 37: 1/s."""
    return ki * kf / (1.0 + kp * kf)


def predicted_ramp_error(slope: float, ki: float, kf: float) -> float:
    """Eq. 39 at steady state: N."""
    return slope / (ki * kf)


@dataclass(frozen=True)
class DecayFit:
    rate: float  # 1/s
    samples: int
    t_start: float
    t_end: float


def fit_decay_rate(
    table: CycleTable, t_from: float, t_to: float, *, upper: float = 0.7, lower: float = 0.1
) -> DecayFit:
    """Fit e(t) = e0 exp(−rate t) to the normal force error between `t_from` and `t_to`,
    using only samples between `lower` and `upper` of the initial error (away from the
    start transient and from the noise floor)."""
    window = (table.t >= t_from) & (table.t <= t_to)
    t = table.t[window]
    e = table.e_f[window, 2]
    e0 = float(np.max(np.abs(e[: max(len(e) // 20, 1)])))
    mask = (np.abs(e) <= upper * e0) & (np.abs(e) >= lower * e0)
    # Keep the first contiguous stretch inside the band (the decay, not later noise).
    indexes = np.flatnonzero(mask)
    if len(indexes) < 10:
        raise ValueError("too few samples in the decay band to fit a rate")
    breaks = np.flatnonzero(np.diff(indexes) > 25)
    stop = indexes[breaks[0]] if len(breaks) else indexes[-1]
    keep = indexes[indexes <= stop]
    slope = np.polyfit(t[keep], np.log(np.abs(e[keep])), 1)[0]
    return DecayFit(float(-slope), len(keep), float(t[keep[0]]), float(t[keep[-1]]))


def mean_force_error(table: CycleTable, t_from: float, t_to: float) -> float:
    window = (table.t >= t_from) & (table.t <= t_to)
    if not np.any(window):
        raise ValueError(f"no samples between {t_from} and {t_to} s")
    return float(np.mean(table.e_f[window, 2]))
