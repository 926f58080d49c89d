"""The symbolic RNEA equals pinocchio.rnea to 1e-10 (armature and gravity included), and
its trajectory form equals the Pinocchio callback, values and Jacobians."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

import robots
from cbopt.dynamics import (
    DrivenJoints,
    InverseDynamicsCallback,
    symbolic_inverse_dynamics,
    symbolic_rnea,
)


@pytest.mark.parametrize("name", ["two_link_arm", "ubot", "panda"])
def test_symbolic_rnea_equals_pinocchio(name, rng):
    robot = robots.load(name)  # a fresh model: the armature is changed below
    robot.model.armature[:] = rng.uniform(0.0, 0.2, robot.nv)
    robot.model.gravity.linear = np.array([0.3, -0.2, -9.7])
    rnea = symbolic_rnea(robot)
    data = robot.model.createData()
    for _ in range(5):
        q = robot.random_configuration(rng)
        v, a = rng.normal(size=(2, robot.nv))
        got = np.asarray(rnea(q, v, a)).ravel()
        np.testing.assert_allclose(got, pin.rnea(robot.model, data, q, v, a), rtol=0, atol=1e-10)


def test_trajectory_form_equals_the_callback(ubot, rng):
    driven = DrivenJoints.of(ubot, ["left_wheel_joint", "right_arm"])
    n = 4
    symbolic = symbolic_inverse_dynamics(driven, n)
    callback = InverseDynamicsCallback(driven, n)
    syms = [ca.MX.sym(s, driven.n_dof, n) for s in ("x", "xd", "xdd")]
    flat = ca.vertcat(*(ca.vec(s) for s in syms))
    pair = ca.Function(
        "pair", syms,
        [f(*syms) for f in (symbolic, callback)]
        + [ca.jacobian(ca.vec(f(*syms)), flat) for f in (symbolic, callback)],
    )  # fmt: skip
    X = [rng.normal(size=(driven.n_dof, n)) for _ in range(3)]
    tau_s, tau_c, jac_s, jac_c = (np.asarray(m) for m in pair(*X))
    np.testing.assert_allclose(tau_s, tau_c, rtol=0, atol=1e-10)
    np.testing.assert_allclose(jac_s, jac_c, rtol=0, atol=1e-9)
