"""Control Basis: closed-loop controllers composed by strict priority.

A primitive controller φ_σ^τ descends a potential φ computed from input resources σ
(sensors) by driving output resources τ (joints). ``φ2 ◁ φ1`` (φ2 *subject to* φ1) lets
φ2 act only in the null space of φ1; each primitive is one level of a strict
hierarchical QP (:mod:`cbopt.cb.hqp`).
"""

from __future__ import annotations

from cbopt.cb import hqp

__all__ = ["hqp"]
