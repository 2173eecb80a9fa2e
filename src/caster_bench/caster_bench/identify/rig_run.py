"""Recording a free swing on the swivel rig: the rig node and the recorder on DDS.

:func:`record_swing` starts ``caster_sim/swivel_rig_node`` and ``caster_bench/
recorder_node`` as processes (:class:`caster_bench.bench.processes.Bench`, resolved as
``ros2 run`` does), waits until the rig answers, calls ``/swivel_rig/release`` once a
held stretch is recorded, waits on ``/clock`` and the rig's ``/diagnostics`` until the
pendulum has stopped for good (plus a tail of rest), stops both nodes and returns the bag.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass
from typing import Any, Mapping

from caster_sim.ros.contract import RIG_NODE, RIG_RELEASE_SERVICE

from ..bench.definition import RECORDER, NodeProcess
from ..bench.processes import Bench, BenchError

RELEASE_SERVICE = RIG_RELEASE_SERVICE
HELD_BEFORE_S = 0.3      # simulated seconds of held pendulum recorded before the release
REST_TAIL_S = 1.0        # simulated seconds of rest recorded after the stop


@dataclass
class SwingRun:
    """What a recorded swing produced: the bag and the rig's own account of it."""

    bag: str
    released_at_s: float
    rest_at_s: float
    turns: int


def rig_nodes(parameters: Mapping[str, Any], real_time_factor: float, bag: str
              ) -> list[NodeProcess]:
    """Return the recorder (first: the rig waits for its subscription) and the rig node."""
    return [
        NodeProcess('caster_bench', 'recorder_node', RECORDER, (), {
            'output_dir': os.path.dirname(bag), 'bag_name': os.path.basename(bag),
            'use_sim_time': False}),
        NodeProcess('caster_sim', 'swivel_rig_node', RIG_NODE, (), {
            **parameters, 'real_time_factor': float(real_time_factor),
            'wait_for_subscribers': 1, 'use_sim_time': False}),
    ]


class _RigClient:
    """A node in a private context: the rig's status, /clock and the release service."""

    def __init__(self):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from std_srvs.srv import Trigger

        self._trigger = Trigger
        self._context = Context()
        rclpy.init(context=self._context)
        self.status: dict[str, str] = {}
        self._lock = threading.Lock()
        self.node = Node(f'caster_bench_rig_{os.getpid()}', context=self._context,
                         start_parameter_services=False,
                         parameter_overrides=[Parameter('use_sim_time', value=True)])
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 100)
        self._release = self.node.create_client(Trigger, RELEASE_SERVICE)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self.node)
        self._thread = threading.Thread(target=self._executor.spin, daemon=True)
        self._thread.start()

    def _on_diag(self, msg) -> None:
        for st in msg.status:
            if st.name == RIG_NODE:
                with self._lock:
                    self.status = {kv.key: kv.value for kv in st.values}

    def state(self) -> dict[str, str]:
        with self._lock:
            return dict(self.status)

    def now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def ready(self) -> bool:
        return self._release.service_is_ready() and bool(self.state()) and self.now() > 0.0

    def release(self, timeout: float) -> str:
        done = threading.Event()
        future = self._release.call_async(self._trigger.Request())
        future.add_done_callback(lambda _: done.set())
        if not done.wait(timeout):
            raise BenchError(f'no answer from {RELEASE_SERVICE} within {timeout:g} s')
        return future.result().message

    def close(self) -> None:
        self._executor.shutdown(timeout_sec=2.0)
        self._thread.join(5.0)
        self.node.destroy_node()
        self._context.try_shutdown()


def record_swing(parameters: Mapping[str, Any], bag: str, real_time_factor: float = 5.0,
                 max_swing_s: float = 300.0, timeout: float = 120.0, say=print,
                 stop: threading.Event | None = None, output=None) -> SwingRun:
    """Record one free swing into the new bag directory ``bag`` (module docstring).

    ``max_swing_s`` simulated seconds after the release without a stop, or ``timeout``
    wall seconds for the nodes to come up, raise BenchError; so does a node that dies.
    """
    stop = stop or threading.Event()
    bench = Bench(rig_nodes(parameters, real_time_factor, bag), output=output)
    client = None
    done = False
    try:
        bench.start()
        client = _RigClient()
        deadline = time.monotonic() + timeout
        while not (client.ready() and client.now() >= HELD_BEFORE_S):
            bench.check()
            if stop.is_set():
                raise BenchError('interrupted before the release')
            if time.monotonic() > deadline:
                raise BenchError(f'the rig did not come up within {timeout:g} s (no '
                                 f'{RELEASE_SERVICE}, /clock or /diagnostics)')
            time.sleep(0.02)
        say(client.release(10.0))
        t_release = client.now()
        while True:
            bench.check()
            if stop.is_set():
                raise BenchError('interrupted while the pendulum swings')
            st = client.state()
            rest = st.get('rest_at_s', '')
            if st.get('state') == 'resting' and rest and client.now() >= float(rest) + \
                    REST_TAIL_S:
                break
            if client.now() > t_release + max_swing_s:
                raise BenchError(f'the swing has not died out {max_swing_s:g} simulated '
                                 'seconds after the release')
            time.sleep(0.02)
        say(f'the pendulum stopped for good at t={float(rest):.3f} s after '
            f'{st.get("turns")} reversals')
        done = True
        return SwingRun(bag, float(st['released_at_s']), float(rest), int(st['turns']))
    finally:
        if client is not None:
            client.close()
        codes = bench.stop()
        bad = {k: c for k, c in codes.items() if c not in (0, None)}
        if bad and done:
            raise BenchError('node(s) did not stop cleanly: ' + ', '.join(
                f'/{k} ({c})' for k, c in bad.items()))
