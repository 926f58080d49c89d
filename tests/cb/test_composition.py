"""φ2 ◁ φ1 composites and the convergence predicate on its own."""

from __future__ import annotations

import pytest

import robots
from cbopt import cb
from cbopt.cb.convergence import ConvergencePredicate, ConvergenceSettings, Status
from cbopt.errors import InputError


@pytest.fixture(scope="module")
def parts(ubot):
    left = cb.FramePosition(ubot, "left_hand", [0.3, 0.2, 0.7], "left_arm", name="left")
    right = cb.FramePosition(ubot, "right_hand", [0.3, -0.2, 0.7], "right_arm", name="right")
    posture = cb.Posture(ubot, name="posture")
    return left, right, posture


def test_subject_to_chains_equal_stack(parts):
    left, right, posture = parts
    chained = posture.subject_to(right.subject_to(left))
    stacked = cb.stack(left, right, posture)
    assert chained.levels == stacked.levels == ((left,), (right,), (posture,))
    assert str(stacked) == "posture ◁ right ◁ left"
    assert cb.stack(left).subject_to(right).levels == ((right,), (left,))


def test_same_priority_controllers_share_a_level(parts):
    left, right, posture = parts
    composite = cb.stack((left, right), posture)
    assert composite.levels == ((left, right), (posture,))
    assert composite.controllers == (left, right, posture)
    assert str(composite) == "posture ◁ (left, right)"
    assert len(composite) == 2


def test_the_first_levels_of_a_stack_keep_their_weights(parts):
    left, right, posture = parts
    composite = cb.stack((cb.Weighted(left, 2.0), right), posture)
    head = composite.upto(1)
    assert head.levels == ((left, right),) and head.weights == ((2.0, 1.0),)
    assert composite.upto(2).levels == composite.levels
    for count in (0, 3):
        with pytest.raises(InputError, match=f"no first {count}"):
            composite.upto(count)


def test_bad_composites_are_refused(parts, panda):
    left, _, posture = parts
    with pytest.raises(InputError, match="twice"):
        cb.stack(left, posture, left)
    with pytest.raises(InputError, match="drives"):
        cb.stack(left, cb.Posture(panda))
    with pytest.raises(InputError, match="at least one"):
        cb.stack()
    with pytest.raises(InputError, match="controllers"):
        cb.stack(left, "posture")
    with pytest.raises(InputError, match="empty"):
        cb.Composite([()])


# ---------------------------------------------------------------------- the predicate alone
def feed(predicate, potentials, commanded):
    return [str(predicate.update(p, c)) for p, c in zip(potentials, commanded, strict=True)]


def test_predicate_needs_a_full_window_not_one_sample():
    predicate = ConvergencePredicate(ConvergenceSettings(window=5))
    assert str(predicate.status) == "X"
    trace = feed(predicate, [1.0] * 5, [0.0] * 5)
    assert trace == ["0", "0", "0", "0", "1"]


def test_predicate_turns_one_exactly_once_on_a_decaying_potential():
    predicate = ConvergencePredicate()
    potentials = [0.5 * 0.9 ** (2 * k) for k in range(300)]
    commanded = [p - n for p, n in zip(potentials, potentials[1:] + [potentials[-1]], strict=True)]
    trace = "".join(feed(predicate, potentials, commanded))
    assert trace.count("01") == 1 and trace.endswith("1") and "10" not in trace


def test_flat_but_commanding_is_blocked_not_converged():
    predicate = ConvergencePredicate()
    trace = feed(predicate, [0.3] * 50, [0.01] * 50)  # the command keeps asking for decrease
    assert set(trace) == {"0"} and predicate.blocked


def test_a_rising_potential_leaves_convergence():
    predicate = ConvergencePredicate(ConvergenceSettings(window=4))
    feed(predicate, [1.0, 0.5, 0.0, 0.0, 0.0, 0.0], [0.5, 0.5, 0.0, 0.0, 0.0, 0.0])
    assert predicate.status is Status.CONVERGED
    assert str(predicate.update(0.4, 0.0)) == "0"


def test_undefined_and_stopped():
    predicate = ConvergencePredicate()
    assert str(predicate.undefined()) == "−"
    predicate.update(1.0, 0.0)
    predicate.stop()
    assert predicate.status is Status.NOT_RUNNING and predicate.samples == 0


def test_predicate_settings_are_checked():
    with pytest.raises(InputError, match="window"):
        ConvergenceSettings(window=1)
    with pytest.raises(InputError, match="tolerance"):
        ConvergenceSettings(tolerance=0.0)


def test_controller_without_target_reads_undefined_in_a_composite():
    ubot = robots.load("ubot")
    reach = cb.FramePosition(ubot, "left_hand", tau="left_arm")  # no target yet
    posture = cb.Posture(ubot)
    hqp = cb.HierarchicalQP(ubot)
    hqp.solve(ubot.q0, posture.subject_to(reach), 0.01)
    assert str(hqp.status(reach)) == "−" and str(hqp.status(posture)) == "0"
    reach.target = [0.3, 0.2, 0.7]
    assert str(hqp.status(reach)) == "X"  # a new target restarts the predicate
    hqp.solve(ubot.q0, posture.subject_to(reach), 0.01)
    assert str(hqp.status(reach)) == "0"
    assert [str(s) for s in hqp.statuses] == ["0", "0"]
    hqp.solve(ubot.q0, posture, 0.01)  # dropped from the running composite
    assert str(hqp.status(reach)) == "X"
    hqp.restart()
    assert str(hqp.status(posture)) == "X"
