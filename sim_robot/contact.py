"""Contact of the probe's spherical tip with a plane: rigid or deformable, with friction.

Geometry (see `[cell.tool]`): the TCP is the tip's extreme point along tool z, so the sphere's
centre is c = p_tcp − r z_tool. With the plane through p_0 with unit normal n (out of the
material), the gap is g = n·(c − p_0) − r and the penetration δ = max(0, −g).

Normal force (on the tool, along +n): F_n = max(0, k δ + c_d δ̇) (Kelvin–Voigt; the damping
makes the force jump by c_d·v at touch-down, and the clamp stops it from pulling). For
`deformable` this is
F_e = K_f (x − x_0) (paper eq. 9) plus optional damping; x_0 is the undeformed surface point.
Tangential: regularised Coulomb F_t = −μ F_n v_t / sqrt(|v_t|² + ε²).

Rigid-plane stiffness. A "rigid" contact is only as stiff as the chain that closes it:
1/k = 1/k_plane + 1/k_tip + 1/k_probe + 1/k_sensor + 1/k_mount. A 5 mm steel tip on steel
(Hertz, E* ≈ 115 GPa, 10 N) gives ~1.6e7 N/m, an ATI Gamma ~1.8e7 N/m axially (~9e6 N/m
laterally), a 200 mm aluminium probe Ø20 mm ~1.1e8 N/m axially but ~1e5–1e6 N/m in bending
when the force is not along its axis, and the arm's own structure (not modelled: the links are
rigid) ~1e6 N/m at the TCP. The series value is dominated by the softest links and lands at
1e5–1e6 N/m. We take 1e5 N/m, which is also what makes the paper's gains consistent *in mm/N*:
k_i = 0.03 mm/(N s) = 3e-5 m/(N s), k_p = 2e-7 m/N give (eq. 37) a force rate
k_i k_f / (1 + k_p k_f) = 3.0/1.02 ≈ 2.9 1/s (τ ≈ 0.34 s) at k_f = 1e5 — stable at 25 Hz and
matching the paper's figures; in m/N the rate would be 0.03·1e5/(1 + 20) = 143 1/s, i.e.
5.7 per 40 ms step: unstable at 25 Hz; and at k_f = 1e6 N/m (mm/N) it is 25 1/s, 1.0 per
step: on the edge once the robot's own lag is added.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from forceplan.adapters.cellfile import CellConfig
from forceplan.sim_robot.config import ContactConfig, SimConfig
from forceplan.sim_robot.plant import rpy_to_matrix
from forceplan.sim_robot.world_config import TruthConfig

F64 = NDArray[np.float64]
# Default contact damping as a relaxation time, c = k·τ: materials' losses scale with their
# stiffness; 8 ms puts the rigid plane's contact mode (k = 1e5 N/m against the ~20 kg the TCP
# reflects) near ζ ≈ 0.3, and keeps a soft pad's damping force small next to K_f δ.
DAMPING_TIME_S = 0.008


class PlaneContact:
    """A plane in the arm's base frame; `force` is cheap when there is no contact."""

    def __init__(self, point: F64, normal: F64, cfg: ContactConfig, tip_radius: float) -> None:
        self.point = np.asarray(point, dtype=np.float64)
        self.normal = np.asarray(normal, dtype=np.float64)
        self.enabled = cfg.kind != "none"
        self.k = cfg.stiffness
        self.c = cfg.damping if cfg.damping is not None else DAMPING_TIME_S * cfg.stiffness
        self.mu = cfg.friction_mu
        self.eps2 = cfg.friction_v_eps**2
        self.r = tip_radius
        self._n: tuple[float, float, float] = tuple(self.normal.tolist())
        self._offset = float(self.normal @ self.point) + tip_radius

    def gap(self, p_tcp: F64, z_tool: F64) -> float:
        """Signed distance of the tip sphere from the plane [m] (negative = penetration)."""
        return float(self.normal @ (p_tcp - self.r * z_tool)) - self._offset

    def centre_gap(self, centre: F64) -> float:
        """Same as `gap`, from the sphere's centre."""
        return float(self.normal @ centre) - self._offset

    def force(
        self, p_tcp: F64, z_tool: F64, p_flange: F64, v_flange: F64, w_flange: F64
    ) -> tuple[F64, F64] | None:
        """(force on the tool [N], application point) in the base frame, or None."""
        if not self.enabled:
            return None
        # In floats: numpy on 3-vectors costs 1-2 µs a call (np.cross ~25), and this runs at
        # the physics rate whenever the tip is in contact.
        nx, ny, nz = self._n
        r = self.r
        tx, ty, tz = p_tcp.tolist()
        zx, zy, zz = z_tool.tolist()
        fx, fy, fz = p_flange.tolist()
        vx, vy, vz = v_flange.tolist()
        wx, wy, wz = w_flange.tolist()
        g = nx * (tx - r * zx) + ny * (ty - r * zy) + nz * (tz - r * zz) - self._offset
        if g >= 0.0:
            return None
        cx, cy, cz = tx - r * (zx + nx), ty - r * (zy + ny), tz - r * (zz + nz)  # deepest point
        ax, ay, az = cx - fx, cy - fy, cz - fz
        vcx, vcy, vcz = vx + wy * az - wz * ay, vy + wz * ax - wx * az, vz + wx * ay - wy * ax
        vn = nx * vcx + ny * vcy + nz * vcz
        fn = self.k * (-g) - self.c * vn
        if fn <= 0.0:
            return None
        f = [fn * nx, fn * ny, fn * nz]
        if self.mu > 0.0:
            utx, uty, utz = vcx - vn * nx, vcy - vn * ny, vcz - vn * nz
            scale = self.mu * fn / math.sqrt(utx * utx + uty * uty + utz * utz + self.eps2)
            f = [f[0] - scale * utx, f[1] - scale * uty, f[2] - scale * utz]
        return np.array(f), np.array([cx, cy, cz])


def true_plane(
    cell: CellConfig, sim: SimConfig, truth: TruthConfig, base: pin.SE3
) -> PlaneContact | None:
    """`[cell.surface]` as it really is, in the arm's true base frame: the point moved and the
    normal turned by `[sim.truth].surface_error` (in the cell frame), the stiffness and damping
    scaled by `surface_stiffness_factor`."""
    if cell.surface is None or sim.contact.kind == "none":
        return None
    err = truth.surface_error
    point = np.array(cell.surface.point) + np.array(err.xyz)
    normal = rpy_to_matrix(err.rpy) @ np.array(cell.surface.normal)
    cfg = sim.contact
    factor = truth.surface_stiffness_factor
    if factor != 1.0:
        damping = None if cfg.damping is None else cfg.damping * factor
        cfg = cfg.model_copy(update={"stiffness": cfg.stiffness * factor, "damping": damping})
    inv = base.inverse()
    return PlaneContact(inv.act(point), inv.rotation @ normal, cfg, cell.tool.tip_radius)
