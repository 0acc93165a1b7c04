"""Assertions shared by the tests."""

from __future__ import annotations

import numpy as np


def assert_close(
    actual: object, desired: object, *, atol: float = 0.0, rtol: float = 1e-7, err_msg: str = ""
) -> None:
    """np.testing.assert_allclose for Optional arrays (None fails)."""
    assert actual is not None, err_msg
    np.testing.assert_allclose(
        np.asarray(actual, dtype=np.float64),
        np.asarray(desired, dtype=np.float64),
        atol=atol,
        rtol=rtol,
        err_msg=err_msg,
    )
