"""Helpers for integration tests against the real executables on real DDS (no mocks).

Two pieces, usable from any test module (``from tests.integration._harness import ...``):

* :class:`NodeProcess` starts an executable **resolved through the ament index exactly as
  ``ros2 run PKG EXE`` does** (:func:`executable`: ``get_package_prefix(PKG)/lib/PKG/EXE``)
  as a subprocess with the test's environment (the repository conftest puts a reserved
  ``ROS_DOMAIN_ID`` and ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` into ``os.environ``; the
  ``ros_env`` fixture is a copy of it), collects its stdout+stderr line by line, and stops
  it with SIGINT (what Ctrl-C sends) and checks that it exited cleanly::

      with NodeProcess('caster_sim', 'sim_node', params={'real_time_factor': 3.0},
                       env=ros_env) as sim:
          ...
      # leaving the block: SIGINT, wait, assert exit code 0 and no traceback

* :class:`RosHelper` is the test side: a private ``rclpy.Context`` per test, one node and
  a ``SingleThreadedExecutor`` spinning in a background thread (as rclpy's own tests do),
  with blocking helpers for the usual checks: record a topic (:meth:`RosHelper.record`,
  raw CDR by default so that a test keeps up with kHz streams; messages are deserialized
  on demand), publish, call a service, set/get another node's parameters through its
  ``SetParameters`` / ``GetParameters`` services (what ``ros2 param set/get`` call)::

      with RosHelper('test_imu') as ros:
          imu = ros.record('/caster/imu', Imu, qos=10)
          imu.wait_for_count(100, timeout=30)
          results = ros.set_parameters('/caster_sim', {'m_C': -1.0})

Everything blocks with a timeout and fails with a message saying what was awaited.
"""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import threading
import time
from typing import Any, Callable, Iterable, Mapping, Optional, Sequence

import rclpy
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

from tests.integration._executables import executable

STARTUP_TIMEOUT_S = 180.0   # a bound for a loaded machine (setup.sh compiled the physics already)
STOP_TIMEOUT_S = 15.0

# Reliable, and deep: a KEEP_LAST reader silently drops the oldest samples when it lags
# behind by `depth` messages, and a test process on a loaded 2-core machine can stall for
# a good fraction of a second. 10,000 samples = 3.3 s of the Imu at real_time_factor 3, so
# a gap in the received stamps means the publisher did not send the sample.
SENSOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                        reliability=ReliabilityPolicy.RELIABLE)


# --- processes -----------------------------------------------------------------------------

def ros_value(value: Any) -> str:
    """Return a Python value written for ``-p name:=value`` (parsed as YAML by rcl)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        if math.isnan(value):
            return '.nan'
        if math.isinf(value):
            return '.inf' if value > 0 else '-.inf'
        return repr(value)              # always has a '.' or 'e': stays a double
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(ros_value(v) for v in value) + ']'
    return str(value)


def ros_args(params: Optional[Mapping[str, Any]] = None,
             params_files: Sequence[str] = (), extra: Sequence[str] = ()) -> list[str]:
    """``--ros-args --params-file F ... -p k:=v ...`` (later -p win over the files)."""
    args = ['--ros-args']
    for f in params_files:
        args += ['--params-file', str(f)]
    for k, v in (params or {}).items():
        args += ['-p', f'{k}:={ros_value(v)}']
    return args + list(extra)


class NodeProcess:
    """A real executable (see :func:`executable`) running as a subprocess.

    Args:
        package, name: as for ``ros2 run``.
        params: ``-p`` parameters; params_files: ``--params-file`` arguments;
        args: more arguments after them (inside ``--ros-args``).
        env: environment (default: a copy of ``os.environ``, i.e. this test run's DDS
            domain); ``PYTHONUNBUFFERED=1`` and unbuffered rcutils logging are added so
            output arrives line by line.
        check_exit: on leaving the ``with`` block, assert a clean exit (code 0, no
            traceback in the output).
    """

    def __init__(self, package: str, name: str, params: Optional[Mapping[str, Any]] = None,
                 params_files: Sequence[str] = (), args: Sequence[str] = (),
                 env: Optional[Mapping[str, str]] = None, check_exit: bool = True):
        self.package, self.name = package, name
        self.path = executable(package, name)
        self.cmd = [self.path] + ros_args(params, params_files, args)
        self.env = dict(os.environ if env is None else env)
        self.env.setdefault('PYTHONUNBUFFERED', '1')
        self.env.setdefault('RCUTILS_LOGGING_BUFFERED_STREAM', '0')
        assert 'ROS_DOMAIN_ID' in self.env, 'no ROS_DOMAIN_ID: tests must run isolated'
        self.check_exit = check_exit
        self._lines: list[str] = []
        self._cond = threading.Condition()
        self.proc: Optional[subprocess.Popen] = None
        self.returncode: Optional[int] = None

    # lifecycle
    def start(self) -> 'NodeProcess':
        self.proc = subprocess.Popen(self.cmd, env=self.env, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     text=True, bufsize=1, start_new_session=True)
        self._reader = threading.Thread(target=self._read, daemon=True,
                                        name=f'output of {self.name}')
        self._reader.start()
        return self

    def _read(self) -> None:
        # CASTER_BENCH_TEST_LOGS=DIR keeps every node's output (of passing tests too)
        log_dir = os.environ.get('CASTER_BENCH_TEST_LOGS')
        log = (open(os.path.join(log_dir, f'{self.name}-{self.proc.pid}.log'), 'w')
               if log_dir else None)
        try:
            for line in self.proc.stdout:
                if log is not None:
                    log.write(line)
                    log.flush()
                with self._cond:
                    self._lines.append(line.rstrip('\n'))
                    self._cond.notify_all()
        finally:
            if log is not None:
                log.close()
        with self._cond:
            self._cond.notify_all()

    def __enter__(self) -> 'NodeProcess':
        return self.start()

    def __exit__(self, exc_type, exc, tb) -> None:
        rc = self.stop()
        if exc_type is not None:
            # the test failed inside the block: show what the node said (pytest prints it)
            print(f'--- output of {self.name} (exit code {rc}) ---\n{self.output}')
        elif self.check_exit:
            self.assert_clean_exit(rc)

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def stop(self, timeout: float = STOP_TIMEOUT_S) -> int:
        """SIGINT (Ctrl-C), wait for the exit; SIGKILL after ``timeout`` (then rc < 0)."""
        if self.proc is None:
            raise RuntimeError('not started')
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
                self._lines.append(f'[harness] {self.name} ignored SIGINT for {timeout} s: '
                                   'killed')
        self._reader.join(5.0)
        self.returncode = self.proc.returncode
        return self.returncode

    def wait_exit(self, timeout: float = STARTUP_TIMEOUT_S) -> int:
        """Wait for the process to end by itself; its exit code."""
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            raise AssertionError(f'{self.name} still running after {timeout} s\n'
                                 + self.output) from None
        self._reader.join(5.0)
        self.returncode = self.proc.returncode
        return self.returncode

    def assert_clean_exit(self, rc: Optional[int] = None) -> None:
        rc = self.returncode if rc is None else rc
        assert rc == 0, f'{self.name} exited with {rc}\n{self.output}'
        assert not tracebacks(self.output), f'{self.name} raised:\n{self.output}'

    # output
    @property
    def output(self) -> str:
        with self._cond:
            return '\n'.join(self._lines)

    def wait_for_output(self, pattern: str, timeout: float = STARTUP_TIMEOUT_S) -> re.Match:
        """Wait until a line matches the regular expression ``pattern``."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        seen = 0
        with self._cond:
            while True:
                for line in self._lines[seen:]:
                    m = rx.search(line)
                    if m:
                        return m
                seen = len(self._lines)
                left = deadline - time.monotonic()
                if left <= 0 or (self.proc.poll() is not None and not self._reader.is_alive()):
                    raise AssertionError(f'{self.name}: no output line matching {pattern!r} '
                                         f'within {timeout} s\n' + '\n'.join(self._lines))
                self._cond.wait(min(left, 0.2))


# --- the test's own node -------------------------------------------------------------------

# rclpy 7.1.6 can print this when the interpreter ends while the executor builds a Task: the
# half-built Task's Future.__del__ reads an attribute that was never set. It is printed by
# Python's "Exception ignored" hook after the node has shut down cleanly, and says nothing
# about the node; every other traceback does.
_RCLPY_TASK_DEL = re.compile(
    r'Exception ignored in: <function Future\.__del__ at 0x[0-9a-f]+>\n'
    r'Traceback \(most recent call last\):\n'
    r'(?:  .*\n)+?'
    r"AttributeError: 'Task' object has no attribute '_exception'\n?")


def tracebacks(output: str) -> bool:
    """Return True if ``output`` holds a traceback other than rclpy's benign Task.__del__ one."""
    return 'Traceback' in _RCLPY_TASK_DEL.sub('', output)


def wait_until(predicate: Callable[[], Any], timeout: float, what: str,
               interval: float = 0.01) -> Any:
    """Poll ``predicate`` until it returns something truthy; AssertionError after timeout."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out after {timeout} s waiting for {what}')
        time.sleep(interval)


class TopicRecorder:
    """Everything received on one topic, with the wall time of arrival.

    ``raw=True`` (the default) stores the serialized CDR bytes (cheapest: a Python
    subscriber keeps up with a few thousand messages per second); :meth:`messages`
    deserializes on demand.
    """

    def __init__(self, helper: 'RosHelper', topic: str, msg_type, qos, raw: bool = True):
        self.topic, self.msg_type, self.raw = topic, msg_type, raw
        self._items: list[tuple[float, Any]] = []
        self._sub = helper.node.create_subscription(msg_type, topic, self._on_msg, qos,
                                                    raw=raw)

    def _on_msg(self, msg) -> None:
        self._items.append((time.monotonic(), msg))

    @property
    def count(self) -> int:
        return len(self._items)

    def clear(self) -> None:
        self._items.clear()

    def items(self, start: int = 0) -> list[tuple[float, Any]]:
        """(arrival time [s, monotonic], message) from index ``start``, deserialized."""
        snap = self._items[start:]
        if not self.raw:
            return list(snap)
        return [(t, deserialize_message(m, self.msg_type)) for t, m in snap]

    def messages(self, start: int = 0) -> list:
        return [m for _, m in self.items(start)]

    def last(self):
        if not self._items:
            return None
        m = self._items[-1][1]
        return deserialize_message(m, self.msg_type) if self.raw else m

    def wait_for_publishers(self, n: int = 1, timeout: float = STARTUP_TIMEOUT_S) -> None:
        """Wait until ``n`` publishers are matched to this subscription.

        Messages sent before discovery matched them are not received.
        """
        wait_until(lambda: self._sub.get_publisher_count() >= n, timeout,
                   f'{n} publisher(s) matched on {self.topic}')

    def wait_for_count(self, n: int, timeout: float = 10.0) -> None:
        wait_until(lambda: self.count >= n, timeout,
                   f'{n} messages on {self.topic} (got {self.count})')

    def wait_for_last(self, predicate: Callable[[Any], bool], timeout: float = 10.0,
                      what: str = '') -> Any:
        """Wait until the latest message satisfies ``predicate``.

        Deserializes only that one: the cheap way to wait on a kHz stream, e.g. for a stamp.
        """
        def check():
            m = self.last()
            return (m,) if m is not None and predicate(m) else None
        return wait_until(check, timeout, what or f'the latest message on {self.topic}')[0]

    def wait_for(self, predicate: Callable[[Any], bool], timeout: float = 10.0,
                 what: str = '') -> Any:
        """Wait for a message (received from now on or already) satisfying ``predicate``.

        Every message is tested (and deserialized) once: for kHz streams prefer
        :meth:`wait_for_count` or :meth:`wait_for_last`.
        """
        checked = [0]

        def find():
            items = self._items
            for i in range(checked[0], len(items)):
                m = items[i][1]
                m = deserialize_message(m, self.msg_type) if self.raw else m
                if predicate(m):
                    return (m,)
            checked[0] = len(items)
            return None
        return wait_until(find, timeout, what or f'a matching message on {self.topic}')[0]


class RosHelper:
    """A private rclpy context, a node and its executor spinning in a thread.

    Use as a context manager (or call :meth:`close`). All waiting methods take a timeout.
    """

    def __init__(self, name: str = 'integration_test'):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self.executor.spin, daemon=True,
                                        name=f'executor of {name}')
        self._thread.start()
        self._publishers: dict[str, Any] = {}
        self._clients: dict[tuple, Any] = {}

    def __enter__(self) -> 'RosHelper':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=5.0)
        self._thread.join(5.0)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)

    # topics
    def record(self, topic: str, msg_type, qos=SENSOR_QOS, raw: bool = True) -> TopicRecorder:
        return TopicRecorder(self, topic, msg_type, qos, raw)

    def publisher(self, topic: str, msg_type, qos=10):
        if topic not in self._publishers:
            self._publishers[topic] = self.node.create_publisher(msg_type, topic, qos)
        return self._publishers[topic]

    def publish(self, topic: str, msg, qos=10, matched: int = 1,
                timeout: float = 10.0) -> None:
        """Publish ``msg`` once at least ``matched`` subscriptions are matched to the publisher.

        A message from a publisher that discovery has not yet matched is lost.
        """
        pub = self.publisher(topic, type(msg), qos)
        wait_until(lambda: pub.get_subscription_count() >= matched, timeout,
                   f'{matched} subscription(s) matched on {topic}')
        pub.publish(msg)

    def wait_for_subscribers(self, topic: str, n: int = 1, timeout: float = 10.0) -> None:
        """Wait until the graph shows ``n`` subscriptions on ``topic`` (any node)."""
        wait_until(lambda: self.node.count_subscribers(topic) >= n, timeout,
                   f'{n} subscriber(s) on {topic}')

    def wait_for_publishers(self, topic: str, n: int = 1, timeout: float = 10.0) -> None:
        wait_until(lambda: self.node.count_publishers(topic) >= n, timeout,
                   f'{n} publisher(s) on {topic}')

    # services
    def client(self, srv_type, name: str):
        key = (srv_type, name)
        if key not in self._clients:
            self._clients[key] = self.node.create_client(srv_type, name)
        return self._clients[key]

    def call(self, srv_type, name: str, request=None, timeout: float = 10.0):
        """Call service ``name`` and return the response (waits for the service first)."""
        cli = self.client(srv_type, name)
        assert cli.wait_for_service(timeout_sec=timeout), f'service {name} not available'
        done = threading.Event()
        future = cli.call_async(srv_type.Request() if request is None else request)
        future.add_done_callback(lambda _: done.set())
        assert done.wait(timeout), f'no response from {name} within {timeout} s'
        return future.result()

    def wait_for_service(self, srv_type, name: str, timeout: float = STARTUP_TIMEOUT_S):
        assert self.client(srv_type, name).wait_for_service(timeout_sec=timeout), \
            f'service {name} not available within {timeout} s'

    # parameters of another node, like `ros2 param set/get`
    def set_parameters(self, node: str, values: Mapping[str, Any],
                       timeout: float = 10.0) -> list[SetParametersResult]:
        """One SetParameters call; each parameter is set on its own (like ros2 param set)."""
        req = SetParameters.Request()
        req.parameters = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        return list(self.call(SetParameters, f'{node}/set_parameters', req, timeout).results)

    def set_parameter(self, node: str, name: str, value: Any,
                      timeout: float = 10.0) -> SetParametersResult:
        return self.set_parameters(node, {name: value}, timeout)[0]

    def get_parameters(self, node: str, names: Iterable[str],
                       timeout: float = 10.0) -> dict[str, Any]:
        names = list(names)
        req = GetParameters.Request(names=names)
        res = self.call(GetParameters, f'{node}/get_parameters', req, timeout)
        return {n: parameter_value_to_python(v) for n, v in zip(names, res.values)}
