"""Rotation helpers for the 250 Hz path that work around a native leak.

pinocchio's ``Quaternion(matrix)`` (its eigenpy binding, pinocchio 3.x/4.1 wheels) leaks about
76 bytes of native memory on every call with a C-ordered numpy array, the order numpy produces
by default (``R.copy()``, ``a @ b``); a Fortran-ordered array, as pinocchio itself returns, does
not leak. Once a robot cycle that is 1.1 MB a minute, 1.6 GB a day, invisible to tracemalloc.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

__all__ = ["quaternion_wxyz"]

FloatArray = NDArray[np.float64]


def quaternion_wxyz(R: ArrayLike) -> FloatArray:
    """The unit quaternion (w, x, y, z) of a rotation matrix, without the leak."""
    quat = pin.Quaternion(np.asfortranarray(R, dtype=np.float64))
    quat.normalize()
    return np.array([quat.w, quat.x, quat.y, quat.z])
