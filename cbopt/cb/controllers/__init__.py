"""Control Basis controller kinds, one module per family (see :mod:`.base` for the math).

========================  ==========================  ==================================
kind                      error ``e``                 σ (reads)
========================  ==========================  ==================================
:class:`FramePosition`    ``p − p*`` (m)              a frame
:class:`FrameOrientation` ``log₃(R*ᵀR)`` (rad)        a frame
:class:`Posture`          ``q ⊖ q*`` on τ             joint encoders
:class:`JointLimits`      depth into the limit margin joint encoders
:class:`FramePose`        ``log₆(T*⁻¹T)`` (m, rad)    a frame
:class:`RelativeFramePose` ``log₆(T*⁻¹T_r⁻¹T)``      two frames
:class:`CenterOfMass`     ``c − c*`` (m)              the centre of mass
:class:`Squeeze`          ``c·(s − s*)`` (m)          both hands and their contact forces
:class:`TrajectoryTracking` ``q ⊖ q*(t)`` on τ        joint encoders and a reference
:class:`FramePositionTracking` ``p − p*(t)`` (m)     a frame and a reference
:class:`FrameOrientationTracking` ``log₃(R*(t)ᵀR)``  a frame and a reference
========================  ==========================  ==================================
"""

from cbopt.cb.controllers.base import Controller, TaskRows
from cbopt.cb.controllers.com import CenterOfMass
from cbopt.cb.controllers.frame import FrameOrientation, FramePosition
from cbopt.cb.controllers.frame_tracking import FrameOrientationTracking, FramePositionTracking
from cbopt.cb.controllers.joint_space import JointLimits, Posture
from cbopt.cb.controllers.pose import FramePose, RelativeFramePose
from cbopt.cb.controllers.squeeze import Squeeze
from cbopt.cb.controllers.tracking import Reference, SampledReference, TrajectoryTracking

__all__ = [
    "CenterOfMass",
    "Controller",
    "FrameOrientation",
    "FrameOrientationTracking",
    "FramePose",
    "FramePosition",
    "FramePositionTracking",
    "JointLimits",
    "Posture",
    "Reference",
    "RelativeFramePose",
    "SampledReference",
    "Squeeze",
    "TaskRows",
    "TrajectoryTracking",
]
