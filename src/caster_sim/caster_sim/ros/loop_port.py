"""The ROS end of sim_node's swivel loop: the torque command subscription and its fast take.

A lockstep period cannot start before its command has come, so the time from receiving a
command to publishing the next sample is the loop's real-time budget (1 ms at 1 kHz).
A full executor spin costs a good part of it (it rebuilds a wait set of every entity of
the node: parameter services, timers, subscriptions), so :class:`DirectTake` waits on a
wait set of this one subscription and takes the message itself, as rclpy's own
``wait_for_message`` does; the executor still serves the subscription between those waits
(the same callback). Commands arrive as CDR bytes and are decoded by
caster_sim.ros.cdr.torque_command (no deserialization).

:meth:`TorquePort.controller_present` tells whether a controller is there: a node that
publishes on the torque topic and subscribes the Imu, with every discovered Imu reader
matched by the simulator's Imu writer (a volatile reader misses samples published before it
matched, and the loop would wait for their commands in vain). Free running starts holding
for commands then; :meth:`TorquePort.awaiting_controller` holds a lockstep start until then.
"""

from __future__ import annotations

import time
from typing import Callable

from geometry_msgs.msg import WrenchStamped
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

from caster_sim.ros.contract import IMU_TOPIC, SWIVEL_TORQUE_QOS, SWIVEL_TORQUE_TOPIC


class DirectTake:
    """Takes the messages of one subscription in a hot loop, without the executor."""

    def __init__(self, node, subscription, on_message: Callable[[object], None]):
        self._sub, self._on_message = subscription, on_message
        self._wait_set = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, node.context.handle)

    def take(self, timeout_s: float) -> bool:
        """Hand one message to ``on_message``, waiting at most ``timeout_s`` [s] for it.

        Return False if none came.
        """
        sub = self._sub
        with sub.handle:
            got = sub.handle.take_message(sub.msg_type, sub.raw)
            if got is None:
                self._wait_set.clear_entities()
                self._wait_set.add_subscription(sub.handle)
                self._wait_set.wait(max(0, int(timeout_s * 1e9)))
                got = sub.handle.take_message(sub.msg_type, sub.raw)
        if got is None:
            return False
        self._on_message(got[0])
        return True

    def serve(self, slice_s: float) -> None:
        """Take and hand on messages as they come, for ``slice_s`` [s] of wall time."""
        end = time.monotonic() + slice_s
        while (left := end - time.monotonic()) > 0.0:
            self.take(left)


class TorquePort:
    """The ``/caster/swivel_torque`` subscription of ``node``.

    ``on_command(raw)`` gets every command's CDR bytes, from the executor or from
    :meth:`take`.
    """

    def __init__(self, node, on_command: Callable[[bytes], None]):
        self._node = node
        self._sub = node.create_subscription(WrenchStamped, SWIVEL_TORQUE_TOPIC, on_command,
                                             SWIVEL_TORQUE_QOS, raw=True)
        self.take = DirectTake(node, self._sub, on_command).take
        self._controller = False

    def rearm(self) -> None:
        """Await a controller again (after a reset: a new one may be joining)."""
        self._controller = False

    def publishers(self) -> int:
        """Return the number of publishers matched on the torque topic."""
        return self._sub.get_publisher_count()

    def controller_present(self, imu_pub) -> bool:
        """Return True when a controller is there (module doc).

        That is a node that publishes commands and subscribes the Imu, with every Imu reader
        in the graph matched by ``imu_pub``.
        """
        node = self._node
        writers = {(i.node_namespace, i.node_name)
                   for i in node.get_publishers_info_by_topic(SWIVEL_TORQUE_TOPIC)}
        if not writers:
            return False
        readers = node.get_subscriptions_info_by_topic(IMU_TOPIC)
        return (bool(writers & {(i.node_namespace, i.node_name) for i in readers})
                and imu_pub.get_subscription_count() >= len(readers))

    def awaiting_controller(self, imu_pub) -> bool:
        """Return True until the controller is there, then False until :meth:`rearm`."""
        if self._controller:
            return False
        self._controller = self.controller_present(imu_pub)
        if self._controller:
            self._node.get_logger().info('a controller is on the loop: lockstep starts')
        return not self._controller
