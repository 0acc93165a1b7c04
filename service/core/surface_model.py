"""What a task believes of its surface: the drawing's plane, or the one estimated in contact.

The task's path is drawn on the nominal plane ([cell.surface]); `place` carries it onto the
believed plane (a point's height above the nominal plane is kept above the believed one), so
the path, the task frame P(x) and the approach follow the estimate once one is accepted. The
estimator (`surface_estimate`) sees one sample per robot cycle in contact; an accepted estimate
is applied every `update_period`, and a refused one is logged and never followed.
"""

from __future__ import annotations

import logging
from typing import Final

import numpy as np

from forceplan.service.config import ExperimentConfig
from forceplan.service.core.robot import FloatArray
from forceplan.service.core.sensing import ArmState
from forceplan.service.core.surface_estimate import (
    EstimationLimits,
    SurfaceEstimate,
    SurfaceEstimator,
)

log = logging.getLogger("forceplan.surface")

# The estimator's limits that [controller.estimation] sets (same names); the others keep their
# defaults.
_LIMITS_IN_FILE: Final = (
    "max_tilt",
    "max_offset",
    "max_stiffness_ratio",
    "min_force",
    "min_spread",
    "min_force_std",
)


class SurfaceBelief:
    """The nominal plane and, with estimation on, the estimator and its accepted estimate."""

    def __init__(self, name: str, config: ExperimentConfig) -> None:
        surface = config.cell.surface
        assert surface is not None  # ExperimentConfig requires it for a surface task
        settings = config.controller.estimation
        self.name = name
        point = np.array(surface.point, dtype=float)
        stiffness = config.controller.gain_rule.stiffness
        self.nominal = SurfaceEstimate.through(point, np.array(surface.normal), stiffness)
        self.current = self.nominal
        self.estimator: SurfaceEstimator | None = None
        if settings.enabled:
            limits = EstimationLimits(**{name: getattr(settings, name) for name in _LIMITS_IN_FILE})
            self.estimator = SurfaceEstimator(self.nominal, point, limits)
        self.update_period = settings.update_period
        self._next_update: float | None = None

    @property
    def normal(self) -> FloatArray:
        return self.current.normal

    def place(self, x: FloatArray) -> FloatArray:
        """A point drawn against the nominal plane, carried onto the believed one."""
        if self.current is self.nominal:
            return np.asarray(x, dtype=float)
        height = float(self.nominal.normal @ x) - self.nominal.offset
        on_nominal = x - self.nominal.normal * height
        return self.current.project(on_nominal) + self.current.normal * height

    def place_velocity(self, v: FloatArray) -> FloatArray:
        """The velocity of a placed path (the derivative of `place`)."""
        if self.current is self.nominal:
            return np.asarray(v, dtype=float)
        n0, n = self.nominal.normal, self.current.normal
        along = float(n0 @ v)
        tangential = v - n0 * along
        return np.asarray(tangential - n * float(n @ tangential) + n * along, dtype=float)

    def sample(self, s: ArmState, reaction: FloatArray, velocity: FloatArray) -> None:
        """One robot cycle in contact: `reaction` the surface on the tool (N, cell frame),
        `velocity` the tool's sliding (m/s)."""
        if self.estimator is not None:
            self.estimator.add(s.x, reaction, velocity)

    def due(self, t: float) -> SurfaceEstimate | None:
        """At an outer step in contact: a newly accepted estimate when one is due, else None."""
        estimator = self.estimator
        if estimator is None:
            return None
        if self._next_update is None:
            self._next_update = t + self.update_period
        if t < self._next_update:
            return None
        self._next_update = t + self.update_period
        problem = estimator.update()
        if problem is not None:
            log.warning("%s: surface estimate refused (not followed): %s", self.name, problem)
            return None
        if estimator.current is self.current:
            return None
        self.current = estimator.current
        return self.current

    def leave_contact(self) -> None:
        """Out of contact: the next contact starts a new update clock."""
        self._next_update = None

    def extra(self) -> dict[str, float]:
        """The estimate beside the nominal values, for the recording ({} without estimation)."""
        estimator = self.estimator
        if estimator is None:
            return {}
        current = self.current
        return {
            "est_tilt_rad": current.tilt_from(self.nominal),
            "est_offset_m": estimator.offset_of(current),
            "est_stiffness": current.stiffness,
            "nominal_stiffness": self.nominal.stiffness,
            "est_normal_x": float(current.normal[0]),
            "est_normal_y": float(current.normal[1]),
            "est_normal_z": float(current.normal[2]),
            "est_samples": float(estimator.samples),
            "est_refused": float(estimator.refused),
            "est_from_path": float(estimator.path_normal),
        }
