"""The PI force law (eq. 22–24) on more than one axis, and its retune, with hand numbers.

The one-axis cases (P + I, the bound, back-calculation, bumpless reset, k_i = 0) are in
test_law_tasks_config.py; here the selection has two axes with different gains, so that an
axis mix-up or a gain applied to the wrong axis shows.
"""

from __future__ import annotations

import numpy as np
import pytest

from forceplan.service.core.law import ForceLaw

SELECTION = np.array([1.0, 0.0, 1.0])  # t1 and z force-controlled, t2 free


def _law(bound: float = 1.0) -> ForceLaw:
    return ForceLaw(
        np.array([1e-4, 2e-4, 3e-4]), np.array([4e-3, 5e-3, 6e-3]), SELECTION.copy(), bound
    )


def test_each_selected_axis_uses_its_own_gains_and_the_free_axis_stays_zero() -> None:
    """e = (2, 7, −1) N over 0.5 s: x_f,1 = 1e-4·2 + 4e-3·(2·0.5) = 4.2e-3 m,
    x_f,3 = 3e-4·(−1) + 6e-3·(−0.5) = −3.3e-3 m, x_f,2 = 0 (not selected), ∫e = (1, 0, −0.5)."""
    law = _law()
    x_f = law.update(np.array([2.0, 7.0, -1.0]), 0.5)
    assert x_f == pytest.approx([4.2e-3, 0.0, -3.3e-3], abs=1e-15)
    assert law.integral == pytest.approx([1.0, 0.0, -0.5])
    assert law.correction == pytest.approx(x_f)
    assert not law.saturated


def test_the_bound_is_on_the_length_of_x_f_over_all_axes() -> None:
    """|x_f| ≤ 5 mm as a vector: the step above gives |(4.2, 0, −3.3)| mm = 5.34 mm, cut to
    5 mm along the same direction; each component alone is under the bound."""
    law = _law(bound=5e-3)
    x_f = law.update(np.array([2.0, 7.0, -1.0]), 0.5)
    length = float(np.hypot(4.2e-3, 3.3e-3))
    assert x_f == pytest.approx(np.array([4.2e-3, 0.0, -3.3e-3]) * (5e-3 / length), abs=1e-15)
    assert law.saturated


def test_reset_drops_a_correction_on_a_free_axis_and_is_bumpless_on_the_others() -> None:
    """reset(x_f = (2e-4, 9e-4, 3e-4), e = (1, 0, 2)): t2 is free, so x_f,2 = 0; the integral
    takes what k_p e does not explain: (2e-4 − 1e-4·1)/4e-3 = 0.025, (3e-4 − 3e-4·2)/6e-3
    = −0.05. A zero-length step with the same error gives x_f back."""
    law = _law()
    law.reset(np.array([2e-4, 9e-4, 3e-4]), np.array([1.0, 0.0, 2.0]))
    assert law.correction == pytest.approx([2e-4, 0.0, 3e-4], abs=1e-15)
    assert law.integral == pytest.approx([0.025, 0.0, -0.05])
    assert law.update(np.array([1.0, 0.0, 2.0]), 0.0) == pytest.approx([2e-4, 0.0, 3e-4])


def test_retune_sets_the_gains_of_the_force_axes_only_and_keeps_x_f() -> None:
    """From x_f = (2e-4, 0, 3e-4), retune to k_p = 1e-4, k_i = 1e-3 with e = (2, 0, 1): the
    free axis keeps k_p = 2e-4, k_i = 5e-3; the integral becomes (2e-4 − 1e-4·2)/1e-3 = 0 and
    (3e-4 − 1e-4·1)/1e-3 = 0.2, so x_f is unchanged at the next zero-length step."""
    law = _law()
    law.reset(np.array([2e-4, 0.0, 3e-4]), np.array([1.0, 0.0, 2.0]))
    law.retune(1e-4, 1e-3, np.array([2.0, 0.0, 1.0]))
    assert law.kp == pytest.approx([1e-4, 2e-4, 1e-4])
    assert law.ki == pytest.approx([1e-3, 5e-3, 1e-3])
    assert law.correction == pytest.approx([2e-4, 0.0, 3e-4])
    assert law.integral == pytest.approx([0.0, 0.0, 0.2], abs=1e-12)
    assert law.update(np.array([2.0, 0.0, 1.0]), 0.0) == pytest.approx([2e-4, 0.0, 3e-4])
    # and the new gains act from then on: 0.1 s more of e_z = 1 N adds 1e-3·0.1 = 1e-4 m.
    assert law.update(np.array([2.0, 0.0, 1.0]), 0.1)[2] == pytest.approx(4e-4)


def test_retune_out_of_saturation_starts_unsaturated() -> None:
    law = _law(bound=1e-3)
    law.update(np.array([0.0, 0.0, 100.0]), 1.0)
    assert law.saturated
    law.retune(1e-5, 1e-4, np.array([0.0, 0.0, 0.0]))
    assert law.saturated is False
    assert law.correction == pytest.approx([0.0, 0.0, 1e-3])
    assert law.integral[2] == pytest.approx(1e-3 / 1e-4)


def test_the_float_update_is_numpys_arithmetic_to_the_bit() -> None:
    """update runs in floats for speed; it must give exactly numpy's e = s e_F,
    ∫ += e dt, x_f = k_p e + k_i ∫ (lockstep runs replay), below the bound."""
    rng = np.random.default_rng(5)
    law = _law(bound=1e3)
    integral = np.zeros(3)
    for _ in range(50):
        error, dt = rng.normal(0.0, 5.0, 3), float(rng.uniform(1e-3, 0.05))
        e = SELECTION * error
        unselected = integral + e * dt
        expected = law.kp * e + law.ki * unselected
        integral = SELECTION * unselected
        got = law.update(error, dt)
        assert got.tobytes() == expected.tobytes()
        assert law.integral.tobytes() == integral.tobytes()
