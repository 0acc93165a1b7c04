"""The force law, the task references and the config validation, with hand numbers."""

from __future__ import annotations

import math
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from forceplan.service.config import (
    CircleTrajectory,
    ConfigError,
    load_experiment,
    parse_experiment,
)
from forceplan.service.core.law import ForceLaw
from forceplan.service.core.supervisor import State, Supervisor
from forceplan.service.core.tasks import ForceSchedule, _circle_basis
from forceplan.service.core.tasks import Path as TaskPath

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "exp1_rigid_circle.toml"
NORMAL = np.array([0.0, -math.sin(math.radians(43.5)), math.cos(math.radians(43.5))])


def _law(kp: float = 2e-7, ki: float = 3e-5, bound: float = 0.005) -> ForceLaw:
    return ForceLaw(np.full(3, kp), np.full(3, ki), np.array([0.0, 0.0, 1.0]), bound)


def test_law_is_p_plus_i_on_the_selected_axis_only() -> None:
    law = _law()
    e = np.array([3.0, -2.0, 4.0])
    x_f = law.update(e, 0.04)
    assert x_f[:2] == pytest.approx([0.0, 0.0])
    assert x_f[2] == pytest.approx(2e-7 * 4.0 + 3e-5 * 4.0 * 0.04)
    x_f = law.update(e, 0.04)
    assert x_f[2] == pytest.approx(2e-7 * 4.0 + 3e-5 * 4.0 * 0.08)


def test_law_bound_stops_the_integral_winding_up() -> None:
    law = _law(bound=1e-3)
    for _ in range(1000):
        x_f = law.update(np.array([0.0, 0.0, 100.0]), 0.04)
    assert np.linalg.norm(x_f) == pytest.approx(1e-3)
    assert law.saturated
    # One step of opposite error leaves saturation at once (no stored windup).
    x_f = law.update(np.array([0.0, 0.0, -10.0]), 0.04)
    assert x_f[2] < 1e-3 - 3e-5 * 10.0 * 0.04 * 0.9


def test_back_calculation_leaves_the_integral_the_bound_less_the_p_term() -> None:
    """Gains where the P term is half the bound, so forgetting it in the back-calculation shows.

    k_p = 1e-4 m/N, k_i = 1e-3 m/(N s), |x_f| ≤ 1e-3 m, e = 5 N over dt = 1 s:
      ∫e = 5 N s, x_f = 1e-4·5 + 1e-3·5 = 5.5e-3 m > 1e-3 m  → clamped to 1e-3 m;
      back-calculated ∫e = (1e-3 − 1e-4·5) / 1e-3 = 0.5 N s   (without the P term: 1.0 N s).
    Then e = 0 for dt = 0: x_f = k_i ∫e = 5e-4 m                  (without: 1e-3 m, still at the
    bound), and e = −5 N for dt = 0: x_f = −5e-4 + 5e-4 = 0 m      (without: 5e-4 m).
    """
    law = _law(kp=1e-4, ki=1e-3, bound=1e-3)
    x_f = law.update(np.array([0.0, 0.0, 5.0]), 1.0)
    assert x_f[2] == pytest.approx(1e-3)
    assert law.saturated
    assert law.integral[2] == pytest.approx(0.5)
    assert law.update(np.zeros(3), 0.0)[2] == pytest.approx(5e-4)
    assert not law.saturated
    assert law.update(np.array([0.0, 0.0, -5.0]), 0.0)[2] == pytest.approx(0.0, abs=1e-12)
    assert law.integral.dtype == np.float64  # a plain float vector, not an object array


def test_a_new_law_and_a_plain_reset_hold_no_correction() -> None:
    """x_f = 0 before the first step (an idle arm records x_f), and reset() without a
    bumpless value starts from x_f = 0, ∫e = 0 and unsaturated again, even from saturation."""
    law = _law()
    assert np.array_equal(law.correction, np.zeros(3))
    assert np.array_equal(law.integral, np.zeros(3))
    assert law.saturated is False
    law.update(np.array([0.0, 0.0, 1e6]), 0.04)  # far beyond the 5 mm bound
    assert law.saturated
    law.reset()
    assert law.saturated is False
    assert np.array_equal(law.correction, np.zeros(3))
    assert np.array_equal(law.integral, np.zeros(3))
    assert law.update(np.array([0.0, 0.0, 4.0]), 0.0)[2] == pytest.approx(2e-7 * 4.0)


def test_a_pure_p_law_stores_no_integral_and_warns_nothing() -> None:
    """k_i = 0 is a valid gain (the config allows non-negative gains): x_f = k_p e only.

    k_p = 0.25, |x_f| ≤ 1 (binary-exact numbers, so "at the bound" is exact): e = 4 gives
    x_f = 1.0, at the bound and so not saturated; e = 8 gives 2.0, clamped to 1.0, and the
    back-calculation, which divides by k_i, must store no integral (∫e = 0); e = −2 then gives
    −0.5 exactly. No division by k_i = 0 may warn (x/0 on the force axis, 0/0 on the others)
    in the loop, in update or in reset."""
    law = _law(kp=0.25, ki=0.0, bound=1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert law.update(np.array([0.0, 0.0, 4.0]), 0.04)[2] == 1.0
        assert not law.saturated
        assert law.update(np.array([0.0, 0.0, 8.0]), 0.04)[2] == 1.0
        assert law.saturated
        assert np.array_equal(law.integral, np.zeros(3))
        assert law.update(np.array([0.0, 0.0, -2.0]), 0.04)[2] == -0.5
        law.reset(np.array([0.0, 0.0, 0.5]), np.array([0.0, 0.0, 2.0]))  # 0.5 − 0.25·2 = 0
        assert np.array_equal(law.integral, np.zeros(3))
        law.reset(np.array([0.0, 0.0, 0.5]))  # 0.5 / k_i
        assert np.array_equal(law.integral, np.zeros(3))
        assert law.correction[2] == 0.5


def test_law_reset_is_bumpless() -> None:
    law = _law()
    law.reset(np.array([0.0, 0.0, 4e-4]), np.array([0.0, 0.0, 2.0]))
    assert law.correction[2] == pytest.approx(4e-4)
    x_f = law.update(np.array([0.0, 0.0, 2.0]), 0.0)
    assert x_f[2] == pytest.approx(4e-4)


def test_discrete_law_on_a_spring_matches_eq_37() -> None:
    # x = x_f exactly (ideal robot), F = k_f x: the error decays at k_i k_f / (1 + k_p k_f).
    kp, ki, kf, dt = 1e-4, 5e-4, 2000.0, 0.004
    law = _law(kp, ki, bound=1.0)
    f_d, x = 10.0, 0.0
    errors = []
    for _ in range(1000):
        e = f_d - kf * x
        errors.append(e)
        # Solve the algebraic loop of the P term as the continuous model does.
        x = float(law.update(np.array([0.0, 0.0, e]), dt)[2])
    rate = -np.polyfit(np.arange(200, 600) * dt, np.log(errors[200:600]), 1)[0]
    assert rate == pytest.approx(ki * kf / (1 + kp * kf), rel=0.1)


def test_circle_matches_the_paper_parametrisation() -> None:
    config = load_experiment(CONFIG)
    path = TaskPath(config.surface_task.trajectory, np.zeros(3), NORMAL)
    c, r, phi = np.array([0.9, 0.0, 0.5]), 0.04, math.radians(43.5)
    for t in (0.0, 7.0, 15.0, 33.0):  # t = 0 is the paper's start point (0, r cos φ, r sin φ)
        w = 2 * math.pi * t / 60.0
        paper = c + np.array(
            [r * math.sin(w), r * math.cos(phi) * math.cos(w), r * math.sin(phi) * math.cos(w)]
        )
        assert path(t).position == pytest.approx(paper, abs=1e-12)
        # On the plane.
        assert float((path(t).position - c) @ NORMAL) == pytest.approx(0.0, abs=1e-12)
    for t in (7.0, 15.0, 33.0):
        h = 1e-6
        numeric = (path(t + h).position - path(t - h).position) / (2 * h)
        assert path(t).velocity == pytest.approx(numeric, abs=1e-8)


def test_the_float_circle_is_numpys_arithmetic_to_the_bit() -> None:
    """The circle is evaluated in floats for speed; it must give exactly numpy's
    c + r sin e1 + r cos e2 and r w (cos e1 - sin e2) (lockstep runs replay)."""
    config = load_experiment(CONFIG)
    stage = config.surface_task.trajectory[0]
    assert isinstance(stage, CircleTrajectory)
    path = TaskPath([stage], np.zeros(3), NORMAL)
    e1, e2 = _circle_basis(stage, NORMAL)
    c, r, w = np.asarray(stage.center, dtype=float), stage.radius, 2 * math.pi / stage.period
    for t in np.linspace(0.0, 61.0, 97).tolist():
        tau = max(t - stage.start, 0.0)
        sin, cos = math.sin(w * tau), math.cos(w * tau)
        got = path(t)
        assert got.position.tobytes() == (c + r * sin * e1 + r * cos * e2).tobytes()
        assert got.velocity.tobytes() == (r * w * (cos * e1 - sin * e2)).tobytes()


def test_force_profiles_and_stages() -> None:
    config = load_experiment(CONFIG)
    forces = ForceSchedule(config.surface_task.force)
    assert forces(0.0) == pytest.approx((1.0, 0.9))
    assert forces(10.0)[0] == pytest.approx(1 + 9 * (1 - math.exp(-1.0)))
    text = CONFIG.read_text().replace(
        "[task.approach]",
        '[[task.force]]\nkind = "ramp"\nstart = 20.0\ninitial = 4.0\nslope = 0.4\n\n'
        "[task.approach]",
    )
    staged = ForceSchedule(parse_experiment(text).surface_task.force)
    assert staged(19.9)[0] == pytest.approx(1 + 9 * (1 - math.exp(-1.99)))
    assert staged(30.0) == pytest.approx((8.0, 0.4))
    staged.override = 12.0
    assert staged(30.0) == (12.0, 0.0)


@pytest.mark.parametrize(
    ("old", "new", "why"),
    [
        ("initial = 1.0\nrise = 9.0", "initial = -1.0\nrise = -9.0", "F_d(60.00 s) = -9.98 N"),
        ("initial = 1.0\nrise = 9.0", "initial = 0.2\nrise = 9.0", "F_d(0.00 s) = 0.20 N"),
        ("rise = 9.0", "rise = 34.5", "F_d(60.00 s) = 35.41 N"),  # above 40 N less 5 N margin
        ("max_force = 40.0", "max_force = 5.0", "leaves no setpoint"),
    ],
)
def test_a_task_whose_force_cannot_push_safely_is_refused(old: str, new: str, why: str) -> None:
    text = CONFIG.read_text().replace(old, new)
    assert text != CONFIG.read_text()
    with pytest.raises(ConfigError, match=re.escape(why)):
        parse_experiment(text, CONFIG)


def test_line_and_hold_stages_continue_from_each_other() -> None:
    text = CONFIG.read_text()
    text = text.replace(
        "[[task.force]]",
        '[[task.trajectory]]\nkind = "line"\nstart = 10.0\ndisplacement = [0.0, 0.0, 0.1]\n'
        'duration = 5.0\n\n[[task.trajectory]]\nkind = "hold"\nstart = 20.0\n\n[[task.force]]',
        1,
    )
    config = parse_experiment(text)
    path = TaskPath(config.surface_task.trajectory, np.zeros(3), NORMAL)
    at_ten = path(10.0).position
    assert path(12.5).position == pytest.approx(at_ten + np.array([0, 0, 0.05]))
    assert path(25.0).position == pytest.approx(at_ten + np.array([0, 0, 0.1]))
    assert path(25.0).velocity == pytest.approx(np.zeros(3))


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("outer_rate_hz = 25.0", "outer_rate_hz = 30.0", "controller.outer_rate_hz"),
        ("kp = 2.0e-7", "kp = -1.0", "controller.kp"),
        ("normal = [0.0, -0.688355, 0.725374]", "normal = [0.0, 0.0, 2.0]", "cell.surface.normal"),
        ("radius = 0.040", "radius = -0.04", "task.surface.trajectory.0.circle.radius"),
        ('kind = "exponential"', 'kind = "banana"', "task.surface.force.0"),
        ("max_force = 40.0", "max_force = 40.0\nmax_forse = 3", "safety.max_forse"),
        ("egm_port = 6511", 'egm_port = "x"', "cell.arms.0.egm_port"),
    ],
)
def test_broken_config_names_the_field(old: str, new: str, field: str) -> None:
    text = CONFIG.read_text()
    assert old in text
    with pytest.raises(ConfigError) as info:
        parse_experiment(text.replace(old, new, 1))
    assert field in str(info.value)


def test_unreadable_or_non_toml_config_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_experiment(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[cell\nname=")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_experiment(bad)


def test_supervisor_rate_limits_and_checks_workspace() -> None:
    config = load_experiment(CONFIG)
    sup = Supervisor("rob1", config.safety)
    here = np.array([0.9, 0.0, 0.5])
    limited = sup.limit_step(here, here + np.array([0.01, 0.0, 0.0]), 0.04)
    assert np.linalg.norm(limited - here) == pytest.approx(0.002)  # max_reference_step
    slow = sup.limit_step(here, here + np.array([0.01, 0.0, 0.0]), 0.004)
    assert np.linalg.norm(slow - here) == pytest.approx(0.1 * 0.004)  # max speed · dt
    assert sup.outside_workspace(here) is None
    assert "outside the workspace" in (sup.outside_workspace(np.array([3.0, 0, 0.5])) or "")
    sup.go(State.APPROACH, "start", 1.0)
    sup.go(State.FAULT, "boom", 2.0)
    assert [(t.source, t.target, t.reason) for t in sup.take_transitions()] == [
        (State.IDLE, State.APPROACH, "start"),
        (State.APPROACH, State.FAULT, "boom"),
    ]
    assert sup.fault_reason == "boom"


def test_the_force_limit_is_exceeded_only_above_it() -> None:
    """exp1's max_force = 40 N: 40 N itself is allowed, anything above retracts and faults."""
    sup = Supervisor("rob1", load_experiment(CONFIG).safety)
    assert sup.force_exceeded(40.0) is None
    assert sup.force_exceeded(39.9) is None
    assert sup.force_exceeded(40.0001) == "normal force 40.0 N above the 40 N limit"
