"""ROS-facing code shared by the nodes of caster_sim and caster_bench: the contract between
the nodes (names, QoS, message layouts), the simulator watch, parameters and the node life
cycle."""
