"""Ready-made tasks on the public API, shared by the problem scripts and open to users.

- :mod:`cbopt.tasks.box`: the report's two-hand box pick-up on the uBot (§4): its Control
  Basis primitives and actions, how a run is judged, the predicate state Q-learning sees,
  and the thresholds that find its subgoals in a demonstration.
- :mod:`cbopt.tasks.panda`: the Franka Panda's pick-and-place with its two fingers: the
  world, the Control Basis actions bound to the box pose sensor, how a run is judged, and
  the predicate state and rewards Q-learning sees.
- :mod:`cbopt.tasks.reach`: a frame reaching a target under the joint-limit level.
"""
