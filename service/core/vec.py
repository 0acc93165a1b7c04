"""Small 3-vector helpers for the 250 Hz path (numpy's general `cross` costs ~50 µs a call)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def cross3(a: FloatArray, b: FloatArray) -> FloatArray:
    """a × b for two 3-vectors."""
    return np.array(
        (
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        )
    )
