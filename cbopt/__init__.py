"""cbopt: robot motor skills from Control Basis controllers and Dynamic Movement Primitives.

A Control Basis (CB) program — closed-loop controllers composed by strict priority, each
one level of a hierarchical QP — runs in a Pinocchio simulator and demonstrates a task; a
DMP learns the demonstration, reproduces it faster and smoother, generalises it to new
goals and time scales, backs off when it is blocked and can be re-optimised for energy.

Where to start
--------------
- ``robots.load("ubot")`` (or ``"two_link_arm"``, ``"panda"`` …): a
  :class:`~cbopt.model.RobotModel`, the robot every other part takes.
- ``notebooks/01_arm_dmp.ipynb``: a reach built from controllers, run, learned by a DMP;
  ``02_ubot_box_pickup.ipynb``: a program learned by Q-learning; ``03_obstacle_recovery``:
  the error monitor and the recovery.
- ``cbopt list`` and ``cbopt run NAME``: the problems (``problems/``), each a report.

The package map (lower layers never import higher ones)
------------------------------------------------------
``cbopt.errors``, ``cbopt.checks``, ``cbopt.sizes``, ``cbopt.interrupts``
    The exception hierarchy (every error a :class:`~cbopt.errors.CBOptError`), argument
    checks, allocation limits; a Ctrl-C that native code swallows, raised again.
``cbopt.model``, ``cbopt.trajectory``, ``cbopt.world``, ``cbopt.sampling``, ``cbopt.files``
    :class:`~cbopt.model.RobotModel` (kinematics, dynamics, joint groups, limits);
    :class:`~cbopt.trajectory.Trajectory` and :class:`~cbopt.trajectory.Event`; the table,
    box and obstacles (:class:`~cbopt.world.World`); time grids; atomic file writes.
``cbopt.sim``
    :class:`~cbopt.sim.Simulator`: forward dynamics with frictional contacts, actuators
    (the one place torques are limited), the computed-torque :class:`~cbopt.sim.JointTracker`.
``cbopt.cb``
    Control Basis: controllers (:class:`~cbopt.cb.FramePosition`, :class:`~cbopt.cb.Posture`
    …), ``φ2.subject_to(φ1)`` and :func:`~cbopt.cb.stack`, the :class:`~cbopt.cb.HierarchicalQP`
    and its limits, convergence predicates; ``cbopt.cb.program`` (programs),
    ``cbopt.cb.learning`` (Q-learning of programs), ``cbopt.cb.hqp`` (the solver).
``cbopt.dmp``
    DMP mathematics (no simulator): :class:`~cbopt.dmp.DMP` (fit, rollout, online runs),
    motion limits, the :class:`~cbopt.dmp.ErrorMonitor` and recoveries
    (:class:`~cbopt.dmp.PhaseReversal`, :class:`~cbopt.dmp.Deflection`), subgoals, the
    energy optimisation (:func:`~cbopt.dmp.optimize_energy`).
``cbopt.execution``
    Where references meet the simulator: :func:`~cbopt.execution.run_program`,
    :func:`~cbopt.execution.execute_trajectory`, :func:`~cbopt.execution.run_supervised`,
    the CB → DMP join (:func:`~cbopt.execution.retime`, subgoals of a demonstration).
``cbopt.tasks``
    Ready-made tasks on the public API: the uBot box pick-up, reaching, the Panda's.
``cbopt.dynamics``
    Inverse dynamics for CasADi (the energy optimisation's model).
``cbopt.viz``
    :class:`~cbopt.viz.scene.Scene` (meshcat: markers, paths, force arrows, offline HTML)
    and :mod:`cbopt.viz.plots` (matplotlib figures).
``cbopt.cli``
    The ``cbopt`` command.

Units are SI throughout (angles in radians); arrays are float64, time along axis 0.
"""
