"""ABB axis angles on the wire against URDF joint angles (IRB 2400's coupled axes 2 and 3)."""

from __future__ import annotations

import numpy as np

from forceplan.adapters.egm.axes import from_abb_axes, to_abb_axes


def test_coupled_axis_3_is_measured_from_the_horizontal() -> None:
    q = np.array([0.1, 0.4, -0.3, 0.5, 0.6, 0.7])
    q_abb = to_abb_axes(q, j23_coupled=True)
    np.testing.assert_allclose(q_abb, [0.1, 0.4, 0.1, 0.5, 0.6, 0.7])
    np.testing.assert_allclose(from_abb_axes(q_abb, j23_coupled=True), q)
    assert q[2] == -0.3  # the input is not changed in place


def test_uncoupled_arms_pass_through() -> None:
    q = np.array([0.1, 0.4, -0.3, 0.5, 0.6, 0.7])
    np.testing.assert_array_equal(to_abb_axes(q, j23_coupled=False), q)
    np.testing.assert_array_equal(from_abb_axes(q, j23_coupled=False), q)
