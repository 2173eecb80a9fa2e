"""``ros2 run caster_bench recorder_node``: node ``/mcap_recorder``, records topics to a bag.

Writes a rosbag2 bag directory (``<output_dir>/<bag_name>/<bag_name>_N.mcap`` +
``metadata.yaml``, see :mod:`caster_bench.bag.writer`). By default every topic of the graph
is recorded, also topics that appear later: a timer polls the graph every
``discovery_period``. The recording itself (raw subscriptions drained by a thread of their
own, loss accounting, writing) is :class:`caster_bench.bag.recorder.Recorder`; this node
declares the parameters, polls the graph, publishes the status on ``/diagnostics``
(status ``mcap_recorder``) and runs the life cycle. Its own timers and parameter services
run in a ``SingleThreadedExecutor`` in the main thread.

SIGINT / SIGTERM finish the bag (summary, final ``metadata.yaml``) and exit 0.
Timers (graph poll, diagnostics) run on the steady clock, whatever ``use_sim_time`` says:
topics are found and reported at once, also before any ``/clock`` and after the
simulator stopped.
Exit status 2: bad parameter (one line naming the value and the limit) or output path
(existing bag, unwritable directory); 1: a write failed while recording (the bag keeps
what was flushed before; the ERROR status is on ``/diagnostics`` first), the bag directory
was deleted, or the final ``metadata.yaml`` could not be written. A ``metadata.yaml`` that
cannot be updated while recording (the directory made read-only) is an ERROR status too,
but the recording goes on into the open file.
"""

from __future__ import annotations

import signal
import sys
import threading

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from caster_sim.ros import param_files
from caster_sim.ros.contract import IMU_QOS
from caster_sim.ros.diagnostics import status_array
from caster_sim.ros.ros_params import (Decl, ValidatedParameters, bool_descriptor,
                                       finite_check, float_descriptor, int_descriptor)
from caster_sim.ros.sim_watch import SimulatorWatch
from caster_sim.ros.spin import init

from caster_bench.bag.recorder import ConfigError, Recorder, RecorderConfig

NODE_NAME = 'mcap_recorder'
FAULT_ACK_TIMEOUT_S = 1.0   # wall time a failed recorder waits for its ERROR to be delivered


def _fd(desc, unit, low, high):
    return float_descriptor(desc, unit, low, high, read_only=True)


def _id(desc, unit, low, high):
    return int_descriptor(desc, unit, low, high, read_only=True)


def _sd(desc, array=False):
    return ParameterDescriptor(
        type=(ParameterType.PARAMETER_STRING_ARRAY if array
              else ParameterType.PARAMETER_STRING), description=desc, read_only=True)


DECLS = [
    Decl('output_dir', '.', _sd('directory in which the bag directory is '
                                'created (must exist and be writable)')),
    Decl('bag_name', '', _sd('name of the bag directory (never overwritten); '
                             'empty: rosbag2_YYYY_MM_DD-HH_MM_SS')),
    Decl('max_bag_duration', 0.0, _fd(
        'split into <bag>_N.mcap files of this much recorded time (0: no split)',
        's', 0.0, 1e9), check=finite_check(0.0, 1e9, unit='s')),
    Decl('max_bag_size', 0, _id('split into files of about this size (0: no '
                                'split; at least 65536 otherwise)', 'bytes', 0, 2**62)),
    Decl('chunk_size', 64 * 1024, _id('MCAP chunk size', 'bytes', 1024, 2**30)),
    Decl('compression', 'zstd', _sd('chunk compression: zstd, lz4, none')),
    Decl('flush_period', 0.5, _fd(
        'the open chunk is handed to the OS at least this often (what a SIGKILL '
        'can lose)', 's', 0.01, 60.0), check=finite_check(0.01, 60.0, unit='s')),
    Decl('checkpoint_period', 2.0, _fd(
        'metadata.yaml is rewritten this often', 's', 0.1, 3600.0),
        check=finite_check(0.1, 3600.0, unit='s')),
    Decl('discovery_period', 0.2, _fd(
        'how often the graph is polled for new topics (steady clock)', 's',
        0.01, 60.0), check=finite_check(0.01, 60.0, unit='s')),
    Decl('diagnostics_period', 1.0, _fd(
        'period of the mcap_recorder status on /diagnostics (steady clock)',
        's', 0.05, 3600.0), check=finite_check(0.05, 3600.0, unit='s')),
    # the simulator's whole kept Imu history: a reader depth below it drops
    # the oldest of the history a late recorder gets at once
    Decl('queue_depth', IMU_QOS.depth, _id(
        'keep-last depth of every recording subscription (absorbs bursts; the '
        "default holds the simulator's whole transient-local Imu history)",
        'messages', 1, 1000000)),
    Decl('include_hidden_topics', False, bool_descriptor(
        "also record topics whose name has a part starting with '_'", read_only=True)),
]
# no default value can say 'empty string array': declared by type, unchecked
TOPICS_DESCRIPTOR = _sd('topics to record (fully qualified); empty: every topic, also '
                        'those that appear later', array=True)
_NOT_CONFIG = ('discovery_period', 'diagnostics_period')


def declarations() -> list[Decl]:
    """Return every parameter of the recorder (``topics`` first, declared by type)."""
    return [Decl('topics', None, TOPICS_DESCRIPTOR)] + DECLS


class RecorderNode(Node):
    """``/mcap_recorder``: the parameters, graph poll and status of a :class:`Recorder`."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        # before 'topics' is declared (by type, outside ValidatedParameters): its given
        # value is checked with the others' (a wrong type named with its file and key)
        param_files.check_node(self.get_name(), self.get_fully_qualified_name(),
                               {d.name: d.descriptor for d in declarations()})
        topics = self.declare_parameter('topics', Parameter.Type.STRING_ARRAY,
                                        TOPICS_DESCRIPTOR).value
        v = ValidatedParameters(self, DECLS).values
        config = RecorderConfig(topics=frozenset(topics or ()), **{
            k: val for k, val in v.items() if k not in _NOT_CONFIG})
        try:
            self.recorder = Recorder(self, config, NODE_NAME)
        except ConfigError:
            self.destroy_node()
            raise
        self.failed = self.recorder.failed
        self.bag_dir = self.recorder.bag_dir
        self._fault: str | None = None   # the fault last published
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.recorder.start()
        self.recorder.discover()
        # steady: the graph poll and the status must not wait for (or stop with) /clock
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(v['discovery_period'], self.recorder.discover, clock=steady)
        self.create_timer(v['diagnostics_period'], self._publish_diagnostics, clock=steady)
        # as every bench node: a simulator that falls silent is reported at once
        self._sim_watch = SimulatorWatch(
            self, on_alive=lambda alive: self._publish_diagnostics())
        topics = self.recorder.config.topics
        self.get_logger().info(
            f'recording to {self.bag_dir} ('
            + ('all topics' if not topics else ', '.join(sorted(topics))) + ')')
        print(f'{NODE_NAME}: recording to {self.bag_dir}', flush=True)

    def check_fault(self) -> None:
        """Publish the status at once when a fault comes or goes (called every spin)."""
        fault = self.recorder.fault
        if fault != self._fault:
            self._fault = fault
            self._publish_diagnostics()

    def _publish_diagnostics(self):
        t = self.recorder.totals
        writer = self.recorder.writer
        error = self.recorder.error
        stale = writer.metadata_error
        if error is not None:
            level, message = DiagnosticStatus.ERROR, f'not recording: {error}'
        elif stale is not None:
            level, message = DiagnosticStatus.ERROR, f'recording, but {stale}'
        elif self._sim_watch.sim_time is not None and not self._sim_watch.alive:
            # only once a simulator was seen: the recorder also records without one
            level = DiagnosticStatus.ERROR
            message = f'{self._sim_watch.describe()}; still recording' + (
                f', LOST: {t.imu_text}' if t.imu_so_far else '')
        elif t.imu_so_far:
            level, message = DiagnosticStatus.WARN, f'recording, LOST: {t.imu_text}'
        else:
            level, message = DiagnosticStatus.OK, 'recording, no Imu sample missing so far'
        values = [('bag', self.bag_dir), ('file', writer.current_file),
                  ('messages', str(t.received)),
                  ('bytes', str(writer.bytes_written)),
                  ('imu_missing', str(t.imu_so_far)),
                  ('other_missing', str(t.other_missing)),
                  ('simulator_alive', 'true' if self._sim_watch.alive else 'false')]
        for name, loss in sorted(t.per_topic.items()):
            values.append((f'received {name}', str(loss.received)))
            if loss.known:
                values.append((f'missing {name}', str(loss.known)))
        self._diag_pub.publish(status_array(self, level, message, values, NODE_NAME,
                                            self.get_fully_qualified_name()))

    def finish(self) -> int:
        """Finish the bag; the exit status.

        After a failure the ERROR status goes out first, delivered (at most a second's
        wait) before the node leaves the graph.
        """
        if self.failed.is_set():
            self.check_fault()
            self._diag_pub.wait_for_all_acked(Duration(seconds=FAULT_ACK_TIMEOUT_S))
        return self.recorder.finish()


def main(argv=None):
    """Run the recorder until SIGINT / SIGTERM or a write failure; the exit status."""
    args = sys.argv if argv is None else argv
    if not init(NODE_NAME, args, signal_handler_options=SignalHandlerOptions.NO):
        return 2
    stop = threading.Event()
    # the bag is finished in the main thread, with the context still up
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        node = RecorderNode()
    except (ConfigError, InvalidParameterValueException, InvalidParameterTypeException,
            ValueError) as exc:
        print(f'{NODE_NAME}: error: {exc}', file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    status = 0
    try:
        while not stop.is_set() and not node.failed.is_set():
            executor.spin_once(timeout_sec=0.1)
            node.check_fault()
    finally:
        status = node.finish()
        executor.remove_node(node)
        node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    sys.exit(main())
