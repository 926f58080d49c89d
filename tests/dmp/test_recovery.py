"""The recovery policies' settings and the deflection's geometry (eqs. 1–2 of
:mod:`cbopt.dmp.recovery`) on the uBot model."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.dmp import Deflection, PhaseReversal
from cbopt.errors import InputError, UnknownNameError


def forces_on(link: str, force, links=("left_hand", "right_hand")):
    return {name: np.asarray(force, float) if name == link else np.zeros(3) for name in links}


def test_the_deflection_goes_perpendicular_to_the_force_and_moves_the_link_by_eq_1(ubot):
    policy = Deflection(ubot, "arms", detour=0.04, retreat=0.01)
    q = ubot.q0.copy()
    x = q[policy.q_columns].copy()
    x_ahead = x.copy()
    x_ahead[1] -= 0.2  # the DMP wants the left hand to go in (−y, roughly)
    push = np.array([0.3, 8.0, 2.0])  # the obstacle pushes the hand back (+y) and up
    memory = policy.remember(q, x_ahead, forces_on("left_hand", push))
    assert memory.link == "left_hand" and memory.force == pytest.approx(np.linalg.norm(push))
    np.testing.assert_allclose(memory.normal, push / np.linalg.norm(push))
    assert abs(memory.tangent @ memory.normal) < 1e-12 and np.linalg.norm(memory.tangent) == (
        pytest.approx(1.0))  # fmt: skip
    wanted = ubot.frame_position(policy.with_dmp_posture(q, x_ahead), "left_hand") - memory.point
    assert memory.tangent @ wanted > 0  # sideways in the direction the DMP wanted to go
    for weight in (0.5, 0.05):  # δx is exact to first order: the miss shrinks as w²
        dx = policy.offset(q, memory, weight)
        moved = ubot.frame_position(policy.with_dmp_posture(q, x + dx), "left_hand")
        expected = weight * (0.01 * memory.normal + 0.04 * memory.tangent)
        miss = np.linalg.norm(moved - memory.point - expected) / np.linalg.norm(expected)
        assert miss < (0.1 if weight == 0.5 else 0.01)
    assert np.all(dx[4:] == 0.0)  # the right arm does not move the left hand


def test_a_head_on_push_goes_over_the_top(ubot):
    policy = Deflection(ubot, "arms")
    q = ubot.q0
    x = q[policy.q_columns]
    hand = ubot.frame_position(q, "left_hand")
    # the DMP's reference is where the hand is, the push straight along −x: no sideways hint
    memory = policy.remember(q, x, forces_on("left_hand", [-5.0, 0.0, 0.0]))
    np.testing.assert_allclose(memory.tangent, [0.0, 0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(memory.point, hand)


def test_weights_and_light_touches(ubot):
    policy = Deflection(ubot, "arms", radius=0.05, fade=0.02, min_force=1.0)
    assert policy.target_weight(0.0) == 1.0 and policy.target_weight(0.05) == 1.0
    assert policy.target_weight(0.06) == pytest.approx(0.5)
    assert policy.target_weight(0.07) == 0.0
    q = ubot.q0
    assert policy.remember(q, q[policy.q_columns], forces_on("left_hand", [0.5, 0, 0])) is None
    assert policy.pressed_link(forces_on("right_hand", [0, 0, 3.0]))[0] == "right_hand"


def test_bad_recovery_settings(ubot):
    with pytest.raises(InputError, match="detour"):
        Deflection(ubot, detour=-0.01)
    with pytest.raises(InputError, match="robot must be a RobotModel"):
        Deflection("ubot")
    with pytest.raises(UnknownNameError):
        Deflection(ubot, joints="tail")
    with pytest.raises(UnknownNameError):
        Deflection(ubot, links=("left_paw",))
    with pytest.raises(InputError, match="max_deflections"):
        Deflection(ubot, max_deflections=1.5)
    with pytest.raises(InputError, match="hold"):
        PhaseReversal(hold=-1.0)
    with pytest.raises(InputError, match="then must be a Deflection"):
        PhaseReversal(then="blocked")
