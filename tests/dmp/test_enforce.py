"""SubgoalEnforcer without a robot: the phase is held at each subgoal until its predicate
holds, the wait is bounded and reported, and an unobstructed run is the DMP's own."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.dmp import DMP
from cbopt.dmp.enforce import EnforcementSettings, SubgoalEnforcer
from cbopt.dmp.subgoals import Subgoal
from cbopt.errors import CBOptError, InputError, NonFiniteError, ShapeError, UnknownNameError

DT = 1e-3


@pytest.fixture(scope="module")
def dmp() -> DMP:
    t = np.linspace(0.0, 1.0, 501)
    x = np.column_stack([np.sin(np.pi * t), t**2])
    return DMP(2, n_basis=20).fit(t, x)


def _run(enforcer, steps, measured=None):
    return np.array([enforcer.step(DT, measured).x for _ in range(steps)])


def test_without_a_miss_the_run_is_the_dmps_own(dmp):
    rollout = dmp.rollout(dt=DT)
    on_path = Subgoal(0.4, rollout.x[400], 0.01, name="via")
    enforcer = SubgoalEnforcer(dmp, [on_path])
    x = _run(enforcer, rollout.n_steps - 1)
    np.testing.assert_allclose(x, rollout.x[1:], atol=1e-12)
    (outcome,) = enforcer.report().outcomes
    assert outcome.reached and outcome.wait == 0.0 and outcome.error == 0.0
    assert outcome.arrived == pytest.approx(0.4)
    assert enforcer.finished


def test_the_phase_is_held_until_the_subgoal_is_reached(dmp):
    rollout = dmp.rollout(dt=DT)
    off_path = Subgoal(0.4, rollout.x[400] + [0.1, -0.05], 0.01, name="via")
    settings = EnforcementSettings(gain=10.0)
    enforcer = SubgoalEnforcer(dmp, [off_path], settings)
    x = _run(enforcer, 1600)
    (outcome,) = enforcer.report().outcomes
    # the reference closes ~0.1 rad to 0.01 at e^{−k t}: ln(10)/10 s
    assert outcome.reached and outcome.wait == pytest.approx(np.log(10) / 10, abs=2 * DT)
    k_release = round((0.4 + outcome.wait) / DT)
    assert off_path.violation(x[k_release - 1]) <= 1e-3
    assert enforcer.movement_time == pytest.approx(1.6 - outcome.wait, abs=2 * DT)
    # after the subgoal the correction fades with the phase: back on the DMP's own path
    longer = dmp.rollout(dt=DT, duration=2.0)
    own = [np.interp(enforcer.movement_time, longer.t, longer.x[:, j]) for j in range(2)]
    np.testing.assert_allclose(x[-1], own, atol=2e-3)
    assert np.abs(enforcer.correction).max() < 2e-3
    assert [e.kind for e in enforcer.report().events] == ["subgoal_hold", "subgoal_reached"]


def test_the_wait_is_bounded_and_a_timeout_reported(dmp):
    rollout = dmp.rollout(dt=DT)
    blocked = rollout.x[0]  # the measured arm never moves: the subgoal can never hold
    subgoals = [Subgoal(0.3, rollout.x[300], 0.01, name="a"),
                Subgoal(0.6, rollout.x[600], 0.01, name="b")]  # fmt: skip
    enforcer = SubgoalEnforcer(dmp, subgoals, EnforcementSettings(max_wait=0.25))
    _run(enforcer, 1600, measured=blocked)
    report = enforcer.report()
    assert report.timed_out == ("a", "b") and report.reached == ()
    assert all(o.wait == pytest.approx(0.25, abs=2 * DT) for o in report.outcomes)
    assert report.total_wait == pytest.approx(0.5, abs=4 * DT)
    assert report.outcome("b").arrived == pytest.approx(0.6 + 0.25, abs=2 * DT)
    with pytest.raises(UnknownNameError, match="expected one of: a, b"):
        report.outcome("c")
    assert [e.kind for e in report.events].count("subgoal_timeout") == 2
    assert enforcer.finished  # the movement ran on after each timeout


def test_a_predicate_and_dwell(dmp):
    calls = []

    def after_half_a_second(check):
        calls.append(check.t)
        return check.t >= 0.5

    sg = Subgoal(0.2, dmp.rollout(dt=DT).x[200], 0.01, predicate=after_half_a_second)
    enforcer = SubgoalEnforcer(dmp, [sg], EnforcementSettings(dwell=0.1))
    _run(enforcer, 800)
    (outcome,) = enforcer.report().outcomes
    assert outcome.name == "subgoal 1" and outcome.reached
    assert outcome.arrived + outcome.wait == pytest.approx(0.6, abs=2 * DT)
    assert min(calls) == pytest.approx(0.2, abs=2 * DT)


@pytest.mark.parametrize(
    ("make", "error", "words"),
    [
        (lambda d: SubgoalEnforcer(d, [Subgoal(0.5, [0.0], 0.1)]), ShapeError, "1 DOF"),
        (lambda d: SubgoalEnforcer(d, [Subgoal(1.5, [0.0, 0.0], 0.1)]), InputError, "after"),
        (lambda d: SubgoalEnforcer(d, [(0.5, [0.0, 0.0], 0.1)]), InputError, "a Subgoal"),
        (lambda d: SubgoalEnforcer("dmp", []), InputError, "must be a DMP"),
        (lambda d: SubgoalEnforcer(d, [], "fast"), InputError, "EnforcementSettings"),
        (lambda d: SubgoalEnforcer(d, []).step(-1.0), InputError, "dt"),
        (lambda d: SubgoalEnforcer(d, []).step(DT, [0.0]), ShapeError, "(2,)"),
        (lambda d: SubgoalEnforcer(d, []).step(DT, [np.nan, 0.0]), NonFiniteError, "finite"),
        (lambda d: EnforcementSettings(max_wait=0.0), InputError, "max_wait"),
        (lambda d: EnforcementSettings(max_wait=1.0, dwell=2.0), InputError, "dwell"),
        (lambda d: Subgoal(0.5, [0.0], 0.1, predicate=3), InputError, "callable"),
        (lambda d: Subgoal(0.5, [0.0, 1.0], 0.1).select([2]), InputError, "out of range"),
    ],
)  # fmt: skip
def test_bad_input(dmp, make, error, words):
    with pytest.raises(error) as info:
        make(dmp)
    assert isinstance(info.value, CBOptError) and words in str(info.value)


def test_select_keeps_the_subgoal_on_fewer_dof():
    sg = Subgoal(0.5, [0.1, 0.2, 0.3], [0.01, 0.02, 0.03], name="grasp").select([2, 0])
    assert sg.name == "grasp" and sg.time == 0.5
    np.testing.assert_array_equal(sg.q, [0.3, 0.1])
    np.testing.assert_array_equal(sg.tol, [0.03, 0.01])
