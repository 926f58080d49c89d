"""InverseDynamicsCallback: values equal pinocchio.rnea, the Jacobian equals finite
differences and is block diagonal, and CasADi's Hessian through it is Gauss–Newton."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from cbopt.dynamics import DrivenJoints, InverseDynamicsCallback
from cbopt.errors import InputError

N = 3  # samples


@pytest.fixture(params=["arm", "ubot"])
def driven(request):
    robot = request.getfixturevalue(request.param)
    if request.param == "arm":
        return DrivenJoints.of(robot)
    # a continuous wheel among the driven joints exercises the (cos, sin) coordinates
    return DrivenJoints.of(robot, ["left_wheel_joint", "right_arm"])


def _trajectory(driven, rng):
    return [rng.normal(scale=0.8, size=(driven.n_dof, N)) for _ in range(3)]


def _pinocchio_torques(driven, X, XD, XDD):
    """τ of the torque joints by pinocchio.rnea, the configuration assembled by hand."""
    model, robot = driven.model.model, driven.model
    data = model.createData()
    out = np.empty((driven.n_tau, N))
    for k in range(N):
        q, v, a = driven.posture.copy(), np.zeros(model.nv), np.zeros(model.nv)
        for j, name in enumerate(driven.joints):
            iq, (iv,) = robot.q_indices(name), robot.v_indices(name)
            q[iq] = [np.cos(X[j, k]), np.sin(X[j, k])] if iq.size == 2 else X[j, k]
            v[iv], a[iv] = XD[j, k], XDD[j, k]
        out[:, k] = pin.rnea(model, data, q, v, a)[robot.v_indices(driven.torque_joints)]
    return out


def test_values_equal_pinocchio_rnea(driven, rng):
    callback = InverseDynamicsCallback(driven, N)
    X, XD, XDD = _trajectory(driven, rng)
    got = np.asarray(callback(X, XD, XDD))
    assert got.shape == (driven.n_tau, N)
    np.testing.assert_allclose(got, _pinocchio_torques(driven, X, XD, XDD), rtol=0, atol=1e-10)


def test_jacobian_equals_finite_differences(driven, rng):
    callback = InverseDynamicsCallback(driven, N)
    syms = [ca.MX.sym(n, driven.n_dof, N) for n in ("x", "xd", "xdd")]
    flat = ca.vertcat(*(ca.vec(s) for s in syms))
    jac = ca.Function("jacobian", syms, [ca.jacobian(ca.vec(callback(*syms)), flat)])
    X = _trajectory(driven, rng)
    J = np.asarray(jac(*X))
    h = 1e-6
    point = np.concatenate([x.ravel(order="F") for x in X])
    size = driven.n_dof * N

    def torques(p):
        parts = [p[i * size : (i + 1) * size].reshape(driven.n_dof, N, order="F") for i in range(3)]
        return np.asarray(callback(*parts)).ravel(order="F")

    for col in range(point.size):
        e = np.zeros(point.size)
        e[col] = h
        fd = (torques(point + e) - torques(point - e)) / (2 * h)
        np.testing.assert_allclose(J[:, col], fd, rtol=1e-6, atol=1e-6)
    # sample k of T depends on sample k of the inputs only, and the sparsity says so
    blocks = np.zeros_like(J, dtype=bool)
    for i in range(3):
        for k in range(N):
            rows = slice(k * driven.n_tau, (k + 1) * driven.n_tau)
            cols = slice(i * size + k * driven.n_dof, i * size + (k + 1) * driven.n_dof)
            blocks[rows, cols] = True
    assert not J[~blocks].any()
    pattern = ca.jacobian_sparsity(ca.vec(callback(*syms)), flat)
    assert pattern.nnz() == blocks.sum()


def test_hessian_through_the_callback_is_gauss_newton(arm, rng):
    driven = DrivenJoints.of(arm)
    callback = InverseDynamicsCallback(driven, N)
    syms = [ca.MX.sym(n, driven.n_dof, N) for n in ("x", "xd", "xdd")]
    flat = ca.vertcat(*(ca.vec(s) for s in syms))
    tau = ca.vec(callback(*syms))
    H, _ = ca.hessian(ca.sumsqr(tau), flat)
    fun = ca.Function("f", syms, [H, ca.jacobian(tau, flat)])
    hess, jac = (np.asarray(m) for m in fun(*_trajectory(driven, rng)))
    np.testing.assert_allclose(hess, 2 * jac.T @ jac, rtol=1e-12, atol=1e-9)


def test_bad_sample_count(arm):
    with pytest.raises(InputError, match="n_samples"):
        InverseDynamicsCallback(DrivenJoints.of(arm), 0)
