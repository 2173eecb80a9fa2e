"""The ``ros2`` command of the default install: ros2cli's verbs on rclpy, no ros2cli needed.

PyPI has no ros2cli, rosbag2 or launch, so this package gives a ROS user the commands
they type, with ros2cli's options, output formats, messages and exit codes (ros2cli's
sources were the reference): ``ros2 run``, ``node``, ``topic``, ``service``, ``param``,
``interface``, and ``bag info|record`` and ``launch`` on the project's own recorder, bag
reader and bench process code. A real ROS 2 installation's ``ros2`` wins when its
environment is sourced (:mod:`.native`). What is not provided says so in one line and
exits 2 (:mod:`.common`).
"""
