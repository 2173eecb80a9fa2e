"""Running the bench: its definition, its processes and an rclpy client to drive it.

- :mod:`.definition`: which nodes make the bench (shared with launch/bench.launch.py);
- :mod:`.processes`: starts them as separate processes resolved like ``ros2 run`` and stops
  them cleanly (:class:`~.processes.Bench`);
- :mod:`.client`: :class:`~.client.BenchClient`, set parameters, fire, wait for verdicts.

The submodules are imported on demand (``client`` needs rclpy, the others do not).
"""
