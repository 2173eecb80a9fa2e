"""The paper's experiment run on the ROS bench: the occurrence speed of each case.

- :mod:`.occurrence_speed`: speeds tried upwards, then bisection, one bag per case
  (``caster-bench occurrence``).
"""
