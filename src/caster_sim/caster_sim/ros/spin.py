"""The Jazzy life cycle of a bench node, shared by every node's ``main()``."""

from __future__ import annotations

import sys
from typing import Callable

import rclpy
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node


def run_node(make_node: Callable[[], Node], name: str, args=None) -> int:
    """Init, build the node, spin until Ctrl-C or shutdown, clean up; exit code.

    Returns 2 when the node refuses a parameter value given at start-up (from
    ``--params-file`` or ``-p``): the reason names the value and the limit.
    """
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = make_node()
        except (InvalidParameterValueException, InvalidParameterTypeException,
                ValueError) as e:
            print(f'{name}: invalid parameter: {e}', file=sys.stderr)
            return 2
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        # Under load a SIGINT can end the context while the executor takes a message, and
        # rclpy then raises from inside spin (ros/joint_state_publisher#117): that is the
        # requested shutdown, not a failure. While the context is still up, it is a bug.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
