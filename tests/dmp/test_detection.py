"""detect_subgoals on synthetic records: convergence and contact changes become subgoals
at the right times, with the demonstrated positions and run-time predicates."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from cbopt.dmp.detection import (
    BoxHeld,
    ContactRecord,
    DetectionSettings,
    HandsFree,
    HandsPress,
    detect_subgoals,
)
from cbopt.dmp.subgoals import SubgoalCheck
from cbopt.errors import CBOptError, InputError, ShapeError
from cbopt.trajectory import Event

T = np.linspace(0.0, 10.0, 1001)
X = np.column_stack([np.sin(T), T / 10])
HANDS = ("left", "right")


def _record() -> ContactRecord:
    """Touch at 2 s, grip (20 N) from 2.5 s, box up 0.15 m over 4–5 s, down over 6–7 s,
    let go at 8 s; a 1 ms impact spike at 1.5 s."""
    force = np.where((T >= 2.0) & (T < 8.0), np.clip((T - 2.0) * 40, 1.0, 20.0), 0.0)
    force[150] = 50.0
    height = 0.3 + 0.15 * np.clip(T - 4, 0, 1) - 0.15 * np.clip(T - 6, 0, 1)
    return ContactRecord({h: force for h in HANDS}, height)


EVENTS = (Event(0.0, "start", "reach"), Event(1.0, "converged", "reach"),
          Event(1.0, "start", "squeeze"), Event(3.0, "converged", "squeeze"),
          Event(9.0, "converged", "release"), Event(9.98, "completed", "program"))  # fmt: skip


def test_convergences_alone():
    subgoals = detect_subgoals(T, X, EVENTS)
    assert [sg.name for sg in subgoals] == ["reach converged", "squeeze converged",
                                            "release converged"]  # fmt: skip
    np.testing.assert_allclose([sg.time for sg in subgoals], [1.0, 3.0, 9.0])
    np.testing.assert_allclose(subgoals[0].q, [np.sin(1.0), 0.1])
    assert all(sg.predicate is None for sg in subgoals)


def test_contact_changes_and_the_clock():
    settings = DetectionSettings(grasp_force=18.0, tol=0.05)
    subgoals = detect_subgoals(T, X, EVENTS, contacts=_record(), settings=settings,
                               time_map=lambda t: 0.5 * t)  # fmt: skip
    by_name = {sg.name: sg for sg in subgoals}
    assert list(by_name) == ["pre-grasp", "grasp", "squeeze converged", "lifted", "placed",
                             "released", "release converged"]  # fmt: skip
    # grip reaches 18 N at 2.45 s (the spike at 1.5 s does not last); free for 0.1 s at
    # 8.1 s; times halved
    expected = {"pre-grasp": 1.0, "grasp": 2.45, "lifted": 4.0 + 0.1 / 0.15,
                "placed": 7.0 - 0.01 / 0.15, "released": 8.1}  # fmt: skip
    for name, t in expected.items():
        assert by_name[name].time == pytest.approx(t / 2, abs=0.011), name
    assert by_name["grasp"].tol.tolist() == [0.05, 0.05]
    assert by_name["grasp"].predicate == HandsPress(HANDS, 9.0)  # half the detection force
    assert isinstance(by_name["squeeze converged"].predicate, HandsPress)  # in contact
    assert by_name["release converged"].predicate is None  # free again
    assert by_name["released"].predicate == HandsFree(HANDS, 0.5)
    lifted = by_name["lifted"].predicate
    assert isinstance(lifted, BoxHeld) and lifted.low == pytest.approx(0.35)


def test_predicates_read_the_sensors():
    grip = HandsPress(HANDS, 10.0)
    x = np.zeros(2)

    def check(fl, fr, z=0.3):
        sensors = SimpleNamespace(contact_forces={"left": np.array([0, fl, 0.0]),
                                                  "right": np.array([0, -fr, 0.0])},
                                  box_pose=np.array([0.3, 0.0, z]))  # fmt: skip
        return SubgoalCheck(0.0, x, x, sensors)

    assert grip(check(12, 11)) and not grip(check(12, 9))
    assert HandsFree(HANDS, 0.5)(check(0.1, 0.0)) and not HandsFree(HANDS, 0.5)(check(0, 1))
    up = BoxHeld(HANDS, 10.0, 0.35, np.inf)
    assert up(check(12, 12, 0.4)) and not up(check(12, 12, 0.3)) and not up(check(1, 12, 0.4))
    with pytest.raises(InputError, match="contact force of 'left'"):
        grip(SubgoalCheck(0.0, x, x, None))


def test_contact_record_of_a_run():
    n = T.size
    forces = {"left": np.tile([3.0, 4.0, 0.0], (n, 1)), "right": np.zeros((n, 3))}
    run = SimpleNamespace(contact_forces=forces, box_pose=np.tile([0, 0, 0.3, 0, 0, 0, 1], (n, 1)))
    record = ContactRecord.of(run, HANDS)
    np.testing.assert_allclose(record.forces["left"], 5.0)
    np.testing.assert_allclose(record.box_height, 0.3)
    with pytest.raises(InputError, match="no contact force for"):
        ContactRecord.of(run, ("left", "head"))


@pytest.mark.parametrize(
    ("call", "error", "words"),
    [
        (lambda: detect_subgoals(T, X[:-1]), ShapeError, "x must have shape"),
        (lambda: detect_subgoals(T[::-1], X), InputError, "increasing"),
        (lambda: detect_subgoals(T, X, [Event(4.0, "timeout", "lift")]), InputError,
         "timed out in step 'lift'"),
        (lambda: detect_subgoals(T, X, ["converged"]), InputError, "must have t, kind"),
        (lambda: detect_subgoals(T, X, contacts={"left": T}), InputError, "ContactRecord"),
        (lambda: detect_subgoals(T[:10], X[:10], contacts=_record()), ShapeError, "samples"),
        (lambda: detect_subgoals(T, X, EVENTS, time_map=lambda t: t[:1]), InputError,
         "time_map"),
        (lambda: detect_subgoals(T, X, settings="loose"), InputError, "DetectionSettings"),
        (lambda: DetectionSettings(grasp_force=0.1), InputError, "at least contact_force"),
        (lambda: DetectionSettings(check_fraction=0.0), InputError, "check_fraction"),
        (lambda: DetectionSettings(tol=-1.0), InputError, "tol"),
        (lambda: ContactRecord({}), InputError, "at least one hand"),
        (lambda: ContactRecord({"l": T}, T[:5]), ShapeError, "one length"),
    ],
)  # fmt: skip
def test_bad_input(call, error, words):
    with pytest.raises(error) as info:
        call()
    assert isinstance(info.value, CBOptError) and words in str(info.value)
