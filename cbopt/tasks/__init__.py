"""Ready-made tasks on the public API, shared by the problem scripts and open to users.

- :mod:`cbopt.tasks.box`: the report's two-hand box pick-up on the uBot (§4): its Control
  Basis primitives and actions, how a run is judged, the predicate state Q-learning sees,
  and the thresholds that find its subgoals in a demonstration.
"""
