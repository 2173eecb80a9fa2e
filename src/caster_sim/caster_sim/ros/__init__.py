"""ROS-facing code shared by the nodes of caster_sim and caster_bench.

The contract between the nodes (names, QoS, message layouts), the simulator watch,
parameters, the diagnostics status and the node life cycle.
"""
