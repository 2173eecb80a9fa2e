"""Fixtures of the recorder/bag tests (helpers in tests/bag/_helpers.py)."""

from __future__ import annotations

import signal
import threading

import pytest

from tests.bag._helpers import Recorder


@pytest.fixture
def start_recorder():
    started: list[Recorder] = []

    def start(*params: str, **kw) -> Recorder:
        r = Recorder(*params, **kw)
        started.append(r)
        return r

    yield start
    for r in started:
        if r.proc.poll() is None:
            r.stop(signal.SIGKILL, timeout=5.0)


@pytest.fixture(scope='module')
def ros_node(ros_domain_id):
    """Yield an rclpy node of the test process (own context), spun in a thread."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('bag_test_driver', context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    th = threading.Thread(target=ex.spin, daemon=True)
    th.start()
    yield node
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)
    th.join(timeout=5.0)
