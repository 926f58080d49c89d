"""Pinocchio's inverse dynamics over a trajectory as a ``casadi.Callback``.

The wheel of Pinocchio on PyPI (``pin``) has no ``pinocchio.casadi``; this module bridges
the two. :class:`InverseDynamicsCallback` maps the sampled coordinates of a trajectory to
the torques of its torque joints (notation: :mod:`cbopt.dynamics.joints`)::

    T[:, k] = τ(X[:, k], Ẋ[:, k], Ẍ[:, k]),   k = 0 … n − 1

with ``X, Ẋ, Ẍ`` of shape ``(n_dof, n)`` and ``T`` of shape ``(n_tau, n)`` (one column per
sample: CasADi stores matrices by column, so a sample is contiguous). Values come from
Pinocchio's RNEA, the Jacobian from its analytical RNEA derivatives (Carpentier & Mansard
2018); the Jacobian is block diagonal (sample ``k`` of ``T`` depends on sample ``k`` of
the inputs only) and declared so, ``n_tau × n_dof`` nonzeros per block and input.

Second derivatives are *declared zero*: the Jacobian's own Jacobian is structurally empty.
CasADi's "exact" Hessian of ``Σ c_k ‖T[:, k]‖²`` is then the Gauss–Newton Hessian
``2 Jᵀ diag(c) J``, positive semi-definite, and a constraint on ``T`` contributes no
curvature to the Hessian of the Lagrangian. For exact second derivatives use the symbolic
RNEA of :mod:`cbopt.dynamics.symbolic` instead.

Both functions keep their last result: CasADi evaluates the Jacobian several times at one
point (for the constraint Jacobian and again inside the Hessian), Pinocchio runs once.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np

from cbopt.checks import FloatArray
from cbopt.dynamics.joints import DrivenJoints
from cbopt.errors import InputError

_INPUTS = ("x", "xd", "xdd")


def _block_diagonal(n: int, rows: int, cols: int) -> ca.Sparsity:
    """Sparsity of ``n`` dense ``rows × cols`` blocks on the diagonal."""
    k, j, i = np.meshgrid(np.arange(n), np.arange(cols), np.arange(rows), indexing="ij")
    return ca.Sparsity.triplet(
        n * rows, n * cols, (k * rows + i).ravel().tolist(), (k * cols + j).ravel().tolist()
    )


class _Memo:
    """The result of the last call, keyed by the bytes of its inputs."""

    def __init__(self) -> None:
        self._key: bytes | None = None
        self._value: Any = None

    def get(self, arrays: list[FloatArray], compute: Callable[..., Any]) -> Any:
        key = b"".join(a.tobytes() for a in arrays)
        if key != self._key:
            self._value = compute(*arrays)
            self._key = key
        return self._value


def _samples(arg: Sequence[ca.DM]) -> list[FloatArray]:
    """The inputs ``X, Ẋ, Ẍ`` of a call as ``(n, n_dof)`` arrays (samples in rows)."""
    return [np.ascontiguousarray(np.asarray(a, dtype=np.float64).T) for a in arg[:3]]


class InverseDynamicsCallback(ca.Callback):
    """``(X, Ẋ, Ẍ) → T``: the torques along ``n_samples`` samples of a trajectory driving
    ``joints`` (module docstring), for use in CasADi expressions and NLPs.

    The Jacobian is analytical (Pinocchio), the second derivatives are zero (Gauss–Newton).
    Keep a reference to the callback while CasADi functions built from it are in use.
    """

    def __init__(self, joints: DrivenJoints, n_samples: int, name: str = "inverse_dynamics"):
        ca.Callback.__init__(self)
        if not isinstance(n_samples, int | np.integer) or n_samples < 1:
            raise InputError(f"n_samples must be an integer ≥ 1, got {n_samples!r}")
        self.joints = joints
        self.n_samples = int(n_samples)
        self._values = _Memo()
        self._derivatives = _Memo()
        self._jacobian: _JacobianCallback | None = None
        self.construct(name, {})

    def torque_derivatives(self, arg: Sequence[ca.DM]) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(∂τ/∂x, ∂τ/∂ẋ, ∂τ/∂ẍ)`` at the samples of the inputs ``arg = [X, Ẋ, Ẍ]``, each
        ``(n, n_tau, n_dof)`` (:meth:`~cbopt.dynamics.DrivenJoints.torque_derivatives`),
        remembered for the last inputs: a Hessian built from them by the caller shares the
        Pinocchio sweep of the Jacobian."""
        return self._derivatives.get(_samples(arg), self.joints.torque_derivatives)

    def get_n_in(self) -> int:
        return 3

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return _INPUTS[i]

    def get_name_out(self, i: int) -> str:
        return "tau"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self.joints.n_dof, self.n_samples)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self.joints.n_tau, self.n_samples)

    def eval(self, arg: Sequence[ca.DM]) -> list[FloatArray]:
        return [self._values.get(_samples(arg), self.joints.torques).T]

    def has_jac_sparsity(self, oind: int, iind: int) -> bool:
        return True

    def get_jac_sparsity(self, oind: int, iind: int, symmetric: bool) -> ca.Sparsity:
        joints = self.joints
        return _block_diagonal(self.n_samples, joints.n_tau, joints.n_dof)

    def has_jacobian(self) -> bool:
        return True

    def get_jacobian(
        self, name: str, inames: Sequence[str], onames: Sequence[str], opts: Mapping[str, Any]
    ) -> ca.Function:
        self._jacobian = _JacobianCallback(self, f"{name}_pinocchio")
        ins = [ca.MX.sym(inames[i], self.sparsity_in(i)) for i in range(3)]
        ins.append(ca.MX.sym(inames[3], self.sparsity_out(0)))
        return ca.Function(name, ins, self._jacobian.call(ins), inames, onames, opts)


class _JacobianCallback(ca.Callback):
    """``(X, Ẋ, Ẍ, T) → (∂T/∂X, ∂T/∂Ẋ, ∂T/∂Ẍ)``, block-diagonal, from Pinocchio's RNEA
    derivatives; its own derivatives are zero (the Gauss–Newton truncation)."""

    def __init__(self, parent: InverseDynamicsCallback, name: str) -> None:
        ca.Callback.__init__(self)
        self._parent = parent
        joints = parent.joints
        self._pattern = _block_diagonal(parent.n_samples, joints.n_tau, joints.n_dof)
        self.construct(name, {})

    def get_n_in(self) -> int:
        return 4

    def get_n_out(self) -> int:
        return 3

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        parent = self._parent
        return parent.sparsity_out(0) if i == 3 else parent.sparsity_in(i)

    def get_sparsity_out(self, i: int) -> ca.Sparsity:
        return self._pattern

    def eval(self, arg: Sequence[ca.DM]) -> list[ca.DM]:
        blocks = self._parent.torque_derivatives(arg)
        # nonzeros column by column: sample k, coordinate j, then the torque rows
        return [ca.DM(self._pattern, d.transpose(0, 2, 1).ravel()) for d in blocks]

    # Zero derivatives: an empty Jacobian sparsity, and forward and reverse modes that
    # return zeros (a zero Jacobian of this Jacobian would be an (n_tau n n_dof n) × (n_dof n)
    # matrix for CasADi to process).
    def has_jac_sparsity(self, oind: int, iind: int) -> bool:
        return True

    def get_jac_sparsity(self, oind: int, iind: int, symmetric: bool) -> ca.Sparsity:
        return ca.Sparsity(self._pattern.numel(), self.sparsity_in(iind).numel())

    def has_forward(self, nfwd: int) -> bool:
        return True

    def get_forward(
        self,
        nfwd: int,
        name: str,
        inames: Sequence[str],
        onames: Sequence[str],
        opts: Mapping[str, Any],
    ) -> ca.Function:
        return self._zero_derivative(name, inames, onames, opts, nfwd, forward=True)

    def has_reverse(self, nadj: int) -> bool:
        return True

    def get_reverse(
        self,
        nadj: int,
        name: str,
        inames: Sequence[str],
        onames: Sequence[str],
        opts: Mapping[str, Any],
    ) -> ca.Function:
        return self._zero_derivative(name, inames, onames, opts, nadj, forward=False)

    def _zero_derivative(
        self,
        name: str,
        inames: Sequence[str],
        onames: Sequence[str],
        opts: Mapping[str, Any],
        n: int,
        *,
        forward: bool,
    ) -> ca.Function:
        """``(inputs, outputs, seeds) → sensitivities``, all zero, for ``n`` directions."""
        ins = [self.sparsity_in(i) for i in range(4)]
        outs = [self._pattern] * 3
        seeds, sens = (ins, outs) if forward else (outs, ins)
        args = [*ins, *outs, *(ca.repmat(sp, 1, n) for sp in seeds)]
        symbols = [ca.MX.sym(nm, sp) for nm, sp in zip(inames, args, strict=True)]
        zeros = [ca.MX(sp.size1(), sp.size2() * n) for sp in sens]
        return ca.Function(name, symbols, zeros, inames, onames, opts)
