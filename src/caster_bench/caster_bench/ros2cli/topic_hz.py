r"""``ros2 topic hz TOPIC``: the publishing rate, printed about once a second.

As ros2topic: the time of each message is taken when it arrives, on the node's clock (wall
time, or ``/clock`` with ``-s/--use-sim-time``; ``--wall-time`` forces wall time), over a
window of the last ``-w`` messages (default 10000), printed as ``average rate: R`` and
``\tmin: ...s max: ...s std dev: ...s window: N`` each time a second of new messages has
come. It waits for the topic to appear (``WARNING: topic [..] does not appear to be
published yet``). The subscription is served by an executor in a thread (a ``spin_once``
loop, as ros2cli has, falls behind above about 1 kHz), raw unless ``--filter`` needs the
message.
"""

from __future__ import annotations

import math
import threading

from rclpy.clock import Clock, ClockType
from rclpy.qos import qos_profile_sensor_data

from .common import add_node_arguments, CliNode, CommandError, positive_int, TARGET_WAIT_S
from .topic_echo import message_class

DEFAULT_WINDOW_SIZE = 10000
NS = 1e9


class RateWindow:
    """The arrival times of a topic's messages and ros2topic's rate statistics over them."""

    def __init__(self, window_size: int = DEFAULT_WINDOW_SIZE):
        self.window_size = window_size
        self.lock = threading.Lock()
        self.t0 = -1
        self.tn = 0
        self.last_printed = 0
        self.times: list[int] = []

    def add(self, now_ns: int) -> str | None:
        """Record a message arriving at ``now_ns``; a line to print when the time reset."""
        with self.lock:
            if now_ns == 0:
                if self.times:
                    self.times = []
                    return 'time has reset, resetting counters'
                return None
            if self.t0 < 0 or self.t0 > now_ns:
                self.t0 = self.tn = now_ns
                self.times = []
            else:
                self.times.append(now_ns - self.tn)
                self.tn = now_ns
            if len(self.times) > self.window_size:
                self.times.pop(0)
        return None

    def report(self) -> str | None:
        """Return the rate line(s) when a second of messages came since the last one, else None."""
        with self.lock:
            if not self.times:
                return None
            if self.last_printed == 0:
                self.last_printed = self.tn
                return None
            if self.tn < self.last_printed + NS:
                return None
            n = len(self.times)
            mean = sum(self.times) / n
            rate = 1.0 / mean if mean > 0 else 0.0
            std = math.sqrt(sum((x - mean) ** 2 for x in self.times) / n)
            lo, hi = min(self.times), max(self.times)
            self.last_printed = self.tn
        return (f'average rate: {rate * NS:.3f}\n\tmin: {lo / NS:.3f}s max: {hi / NS:.3f}s '
                f'std dev: {std / NS:.5f}s window: {n}')


def hz(args) -> int:
    """Print the rate until Ctrl-C."""
    window = RateWindow(args.window_size)
    keep = None
    if args.filter_expr:
        code = compile(args.filter_expr, '<--filter>', 'eval')
        keep = lambda m: eval(code, {}, {'m': m})   # noqa: E731
    with CliNode(args) as cli:
        cls = None
        while cli.ok() and cls is None:
            try:
                cls = message_class(cli, args.topic_name, None, verb='measure')
            except CommandError as exc:
                if 'Could not determine' not in str(exc):
                    raise
                cli.spin_for(TARGET_WAIT_S)      # ros2topic hz waits for the topic forever
        if cls is None:
            return 0
        clock = Clock(clock_type=ClockType.SYSTEM_TIME) if args.use_wtime \
            else cli.node.get_clock()

        def arrived(msg):
            if keep is not None and not keep(msg):
                return
            line = window.add(clock.now().nanoseconds)
            if line:
                print(line)

        cli.node.create_subscription(cls, args.topic_name, arrived, qos_profile_sensor_data,
                                     raw=keep is None)
        spinner = threading.Thread(target=_spin, args=(cli,), daemon=True)
        spinner.start()
        stop = threading.Event()
        while cli.ok() and spinner.is_alive():
            line = window.report()
            if line:
                print(line)
            stop.wait(0.1)
    return 0


def _spin(cli: CliNode) -> None:
    try:
        cli.executor.spin()
    except Exception:   # noqa: B902 - the context was shut down (Ctrl-C): spinning ends
        pass


def register(verbs) -> None:
    """Add ``hz`` to the topic verbs."""
    v = verbs.add_parser('hz', help='Print the average publishing rate to screen')
    v.add_argument('topic_name', help="Name of the ROS topic to listen to (e.g. '/chatter')")
    v.add_argument('--window', '-w', dest='window_size', type=positive_int,
                   default=DEFAULT_WINDOW_SIZE, metavar='WINDOW',
                   help='window size, in # of messages, for calculating rate (default: '
                        f'{DEFAULT_WINDOW_SIZE})')
    v.add_argument('--filter', dest='filter_expr', default=None, metavar='EXPR',
                   help='only measure messages matching the specified Python expression')
    v.add_argument('--wall-time', dest='use_wtime', default=False, action='store_true',
                   help='calculates rate using wall time which can be helpful when clock is '
                        'not published during simulation')
    add_node_arguments(v, daemon=False)
    v.set_defaults(func=hz)
