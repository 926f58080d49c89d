r"""The recursive Newton–Euler algorithm written in CasADi SX from a model's numbers.

:func:`symbolic_rnea` builds ``τ = RNEA(q, v, a)`` of a whole fixed-base
:class:`~cbopt.model.RobotModel` from its :meth:`~cbopt.model.RobotModel.kinematic_tree`
(joint placements, axes, bodies, armature and gravity; revolute, continuous and prismatic
joints) so that CasADi can differentiate it to any order. It follows Pinocchio's
conventions, so it equals ``pinocchio.rnea`` to rounding (tested to 1e-10): spatial motions
``(v, ω)`` and forces ``(f, n)`` of body ``i`` are expressed in its joint frame, the
placement ``(R, p)`` of frame ``i`` in its parent ``λ(i)`` includes the joint motion, and
(Featherstone 2008, §5.3)::

    v_i = X_i v_λ + S_i q̇_i                       X_i v = (Rᵀ(v − p × ω), Rᵀ ω)
    a_i = X_i a_λ + S_i q̈_i + v_i × S_i q̇_i       a_0 = (−g, 0)
    f_i = I_i a_i + v_i ×* I_i v_i                (v, ω) ×* (f, n) = (ω × f, ω × n + v × f)
    τ_i = S_iᵀ f_i + armature_i q̈_i,   f_λ += X_iᵀ f_i,   X_iᵀ f = (R f, R n + p × R f)

with ``S_i = (0, a)`` for a revolute joint of axis ``a`` (rotation ``e^{[a]× θ}``), ``(a, 0)``
for a prismatic one, and ``I_i (v, ω) = (m (v + ω × c), I_c ω + c × m (v + ω × c))`` for a
body of mass ``m``, centre of mass ``c`` and rotational inertia ``I_c`` about it.

:func:`symbolic_inverse_dynamics` wraps it with the same signature as
:class:`~cbopt.dynamics.callback.InverseDynamicsCallback` for a trajectory.

Reference: R. Featherstone (2008). Rigid Body Dynamics Algorithms. Springer.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from cbopt.dynamics.joints import DrivenJoints
from cbopt.model import RobotModel, TreeJoint


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _joint_motion(joint: TreeJoint, q: ca.SX) -> tuple[ca.SX | ca.DM, ca.SX | ca.DM]:
    """Placement ``(R, p)`` of the joint frame in its parent's at coordinates ``q``."""
    rotation, translation = ca.DM(joint.rotation), ca.DM(joint.translation)
    if joint.kind == "prismatic":
        return rotation, translation + rotation @ ca.DM(joint.axis) * q[joint.iq]
    if joint.kind == "continuous":
        c, s = q[joint.iq], q[joint.iq + 1]
    else:
        c, s = ca.cos(q[joint.iq]), ca.sin(q[joint.iq])
    k = _skew(joint.axis)
    spin = ca.DM.eye(3) + s * ca.DM(k) + (1 - c) * ca.DM(k @ k)  # Rodrigues
    return rotation @ spin, translation


def _subspace(joint: TreeJoint) -> tuple[ca.DM, ca.DM]:
    """Linear and angular parts of the motion subspace ``S_i``."""
    axis, zero = ca.DM(joint.axis), ca.DM.zeros(3)
    return (axis, zero) if joint.kind == "prismatic" else (zero, axis)


def symbolic_rnea(model: RobotModel) -> ca.Function:
    """``rnea(q, v, a) → tau`` of the whole ``model`` as an SX ``casadi.Function``
    (equations in the module docstring). Raises :class:`~cbopt.errors.ModelError` for a
    joint other than revolute, continuous or prismatic."""
    tree = model.kinematic_tree()
    q, v, a = ca.SX.sym("q", model.nq), ca.SX.sym("v", model.nv), ca.SX.sym("a", model.nv)
    gravity = ca.DM(model.gravity_acceleration)
    placements, force = [], []
    vel: list[tuple[ca.SX, ca.SX]] = []  # (linear, angular) per joint
    acc: list[tuple[ca.SX, ca.SX]] = []
    for joint in tree:
        R, p = _joint_motion(joint, q)
        s_lin, s_ang = _subspace(joint)
        qd, qdd = v[joint.iv], a[joint.iv]
        if joint.parent < 0:
            v_lin, v_ang = ca.SX.zeros(3), ca.SX.zeros(3)
            a_lin, a_ang = R.T @ (-gravity), ca.SX.zeros(3)
        else:
            (pv, pw), (pa, paw) = vel[joint.parent], acc[joint.parent]
            v_lin, v_ang = R.T @ (pv - ca.cross(p, pw)), R.T @ pw
            a_lin, a_ang = R.T @ (pa - ca.cross(p, paw)), R.T @ paw
        j_lin, j_ang = s_lin * qd, s_ang * qd
        v_lin, v_ang = v_lin + j_lin, v_ang + j_ang
        a_lin = a_lin + s_lin * qdd + ca.cross(v_ang, j_lin) + ca.cross(v_lin, j_ang)
        a_ang = a_ang + s_ang * qdd + ca.cross(v_ang, j_ang)
        m, c, inertia = joint.mass, ca.DM(joint.com), ca.DM(joint.inertia)
        h = m * (v_lin + ca.cross(v_ang, c))  # momentum
        ha = m * (a_lin + ca.cross(a_ang, c))
        f_lin = ha + ca.cross(v_ang, h)
        f_ang = (
            inertia @ a_ang
            + ca.cross(c, ha)
            + ca.cross(v_ang, inertia @ v_ang + ca.cross(c, h))
            + ca.cross(v_lin, h)
        )
        placements.append((R, p))
        vel.append((v_lin, v_ang))
        acc.append((a_lin, a_ang))
        force.append([f_lin, f_ang])
    tau = [ca.SX(0)] * model.nv
    for i in reversed(range(len(tree))):
        joint = tree[i]
        f_lin, f_ang = force[i]
        s_lin, s_ang = _subspace(joint)
        tau[joint.iv] = ca.dot(s_lin, f_lin) + ca.dot(s_ang, f_ang) + joint.armature * a[joint.iv]
        if joint.parent >= 0:
            R, p = placements[i]
            rf = R @ f_lin
            parent = force[joint.parent]
            parent[0] = parent[0] + rf
            parent[1] = parent[1] + R @ f_ang + ca.cross(p, rf)
    return ca.Function("rnea", [q, v, a], [ca.vertcat(*tau)], ["q", "v", "a"], ["tau"])


def symbolic_inverse_dynamics(
    joints: DrivenJoints, n_samples: int, name: str = "inverse_dynamics"
) -> ca.Function:
    """``(X, Ẋ, Ẍ) → T`` over ``n_samples`` samples (shapes as for
    :class:`~cbopt.dynamics.callback.InverseDynamicsCallback`), from :func:`symbolic_rnea`
    with the held joints of ``joints`` fixed at its posture; exact derivatives of every
    order."""
    rnea = symbolic_rnea(joints.model)
    x, xd, xdd = (ca.SX.sym(n, joints.n_dof) for n in ("x", "xd", "xdd"))
    q = ca.SX(ca.DM(joints.posture))
    for j in range(joints.n_dof):
        iq = int(joints.q_index[j])
        if joints.continuous[j]:
            q[iq], q[iq + 1] = ca.cos(x[j]), ca.sin(x[j])
        else:
            q[iq] = x[j]
    v, a = ca.SX.zeros(joints.model.nv), ca.SX.zeros(joints.model.nv)
    for j, iv in enumerate(joints.v_index):
        v[int(iv)], a[int(iv)] = xd[j], xdd[j]
    tau = rnea(q, v, a)[joints.torque_index.tolist()]
    one = ca.Function("sample", [x, xd, xdd], [tau])
    mapped = one.map(int(n_samples))
    X, XD, XDD = (ca.MX.sym(n, joints.n_dof, int(n_samples)) for n in ("x", "xd", "xdd"))
    return ca.Function(name, [X, XD, XDD], [mapped(X, XD, XDD)], ["x", "xd", "xdd"], ["tau"])
