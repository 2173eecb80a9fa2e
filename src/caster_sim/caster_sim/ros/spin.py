"""The Jazzy life cycle of a bench node, shared by every node's ``main()``."""

from __future__ import annotations

import signal
import sys
import threading
from typing import Callable

import rclpy
import rclpy.logging
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

_RCL_PREFIX = 'failed to initialize rcl: '


def init(name: str, args=None, **kwargs) -> bool:
    """``rclpy.init``; False, after one line ``NAME: invalid arguments: ...``, if rcl refuses.

    rcl refuses arguments it cannot parse (a params file that is not valid YAML, a
    malformed ``-p``) with an RCLError whose text spans lines and points into rcl's C
    sources, and logs its own ERROR line first: that log is silenced while rcl parses, and
    the reason is cut to its first line, which names the file or argument.
    """
    level = rclpy.logging.get_logger_level('rcl')
    rclpy.logging.set_logger_level('rcl', rclpy.logging.LoggingSeverity.FATAL)
    try:
        rclpy.init(args=args, **kwargs)
    except _rclpy.RCLError as e:
        reason = str(e).splitlines()[0].strip()
        reason = reason[len(_RCL_PREFIX):] if reason.startswith(_RCL_PREFIX) else reason
        print(f'{name}: invalid arguments: {reason}', file=sys.stderr, flush=True)
        return False
    finally:
        # only undo our own setting: a `--log-level rcl:=...` argument wins
        if rclpy.logging.get_logger_level('rcl') == rclpy.logging.LoggingSeverity.FATAL:
            rclpy.logging.set_logger_level('rcl', level)
    return True


def run_node(make_node: Callable[[], Node], name: str, args=None,
             finish: bool = False) -> int:
    """Init, build the node, spin until Ctrl-C or shutdown, clean up; exit code.

    Returns 2 when rcl cannot parse the arguments (see ``init``) or the node refuses a
    parameter value given at start-up (from ``--params-file`` or ``-p``): the reason names
    the value and the limit.

    With ``finish``, SIGINT and SIGTERM only end the spin between two callbacks (the one
    running completes) and ``node.finish()`` then runs while the context is still up, so
    the node can publish its last messages; rclpy's own handlers would end the context
    (or raise inside a callback) first.
    """
    options = {'signal_handler_options': SignalHandlerOptions.NO} if finish else {}
    if not init(name, args, **options):
        return 2
    stop = threading.Event()
    if finish:
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, lambda *_: stop.set())
    node = None
    try:
        try:
            node = make_node()
        except (InvalidParameterValueException, InvalidParameterTypeException,
                ValueError) as e:
            print(f'{name}: invalid parameter: {e}', file=sys.stderr)
            return 2
        if finish:
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            while not stop.is_set() and rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
            node.finish()
            executor.remove_node(node)
        else:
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
