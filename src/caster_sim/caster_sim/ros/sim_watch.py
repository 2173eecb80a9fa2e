"""Whether the simulator runs, and its clock: one watch for every node but the simulator.

The simulator publishes ``/clock`` on every tick of its 100 Hz wall-clock timer, also while
it holds for subscribers or has diverged, so silence on ``/clock`` means no simulator.
:class:`SimulatorWatch` subscribes ``/clock`` and records the last value and the steady
(wall) time it arrived: :attr:`alive` is a ``/clock`` within :data:`ALIVE_TIMEOUT_S` wall
seconds; a ``/clock`` that goes back, or that comes after the simulator fell silent, is a
restarted simulator (``on_restart``: a new simulator can be well past the old one's time
by the time its first ``/clock`` gets through discovery; one that only stalled for longer
than the timeout is treated the same, which costs nothing but a re-arm). A steady timer
notices the simulator falling silent without any message (``on_alive``). Silence is
counted in the watching node's own running time: a node that was itself stopped
(SIGSTOP, a stall of more than :data:`SELF_STALL_S`) does not take the time it missed for
the simulator's silence, nor the /clock that follows for a restart.

Two simulators in one domain (a second ``sim_node`` started by mistake, or another user's
bench on the same ``ROS_DOMAIN_ID``) make ``/clock`` jump between two times. Each writer
numbers its messages (the DDS publication sequence number), and a restart makes that
number go back once; going back again and again (:data:`CONFLICT_DROPS` times within
:data:`CONFLICT_WINDOW_S`) is two writers. While it lasts, :attr:`alive` is False and
:meth:`describe` says so: no node takes either clock for the simulator's, and the
pendulum refuses to fire.

:func:`default_to_sim_time` makes a node run on the simulator's clock unless the user gave
``use_sim_time`` explicitly (``-p use_sim_time:=false`` keeps the wall clock).
"""

from __future__ import annotations

import math
import time
from typing import Callable, Optional

from rclpy.clock import Clock, ClockType
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg

from .contract import CLOCK_READER_QOS, CLOCK_TOPIC, SIM_NODE

ALIVE_TIMEOUT_S = 1.0      # wall seconds without /clock after which the simulator is gone
CHECK_PERIOD_S = 0.1       # wall period of the silence check
SELF_STALL_S = 0.5         # no callback of the watch for this long: this node was stopped
CONFLICT_DROPS = 3         # /clock sequence numbers going back this often ...
CONFLICT_WINDOW_S = 2.0    # ... within this many wall seconds: two simulators publish


def steady_clock() -> Clock:
    """Return a steady (wall, monotonic) clock for timers that must not stall with /clock."""
    return Clock(clock_type=ClockType.STEADY_TIME)


def default_to_sim_time(node) -> bool:
    """Set ``use_sim_time`` true unless it was given explicitly; return its value.

    Call right after ``Node.__init__``: the bench is a simulation, its nodes follow the
    simulator's clock. An explicit value (``-p``, a parameter file) is left alone.
    """
    # rclpy keeps the --ros-args / params-file values in Node._parameter_overrides (no
    # public accessor in Jazzy; ros_params reads it the same way).
    overrides = getattr(node, '_parameter_overrides', {}) or {}
    if 'use_sim_time' not in overrides:
        node.set_parameters([Parameter('use_sim_time', Parameter.Type.BOOL, True)])
    return bool(node.get_parameter('use_sim_time').value)


class SimulatorWatch:
    """Watches ``/clock`` of the simulator on a node (see the module doc).

    Args:
        node: the node to subscribe on.
        on_clock: ``on_clock(t_s)`` for every /clock message, after any restart callback.
        on_restart: ``on_restart(t_old_s, t_new_s)`` when /clock goes back or comes again
            after silence.
        on_alive: ``on_alive(alive)`` when the simulator starts or stops answering.
    """

    def __init__(self, node, on_clock: Optional[Callable[[float], None]] = None,
                 on_restart: Optional[Callable[[float, float], None]] = None,
                 on_alive: Optional[Callable[[bool], None]] = None,
                 timeout_s: float = ALIVE_TIMEOUT_S):
        self._on_clock, self._on_restart, self._on_alive = on_clock, on_restart, on_alive
        self.timeout_s = float(timeout_s)
        self.sim_time: Optional[float] = None   # the last /clock [s]
        self.sim_time_ns: Optional[int] = None
        self._wall: Optional[float] = None      # steady time of the last /clock
        self.restarts = 0
        self._alive = False
        self._seq: Optional[int] = None         # publication sequence number of the last
        self._drops: list[float] = []           # steady times it went back
        self._span = (math.inf, -math.inf)      # the clocks seen while it went back [s]
        self._was_conflict = False
        self._awake = time.monotonic()           # steady time of the last callback
        node.create_subscription(ClockMsg, CLOCK_TOPIC, self._on_msg, CLOCK_READER_QOS)
        node.create_timer(CHECK_PERIOD_S, self._check, clock=steady_clock())

    @property
    def alive(self) -> bool:
        """A /clock arrived within ``timeout_s`` wall seconds, from one simulator.

        Asked from another callback of the node right after it was stopped, the time it
        missed is left out first (as in the watch's own callbacks).
        """
        now = time.monotonic()
        self._woke(now)
        return (self._wall is not None and now - self._wall <= self.timeout_s
                and not self.conflict)

    @property
    def conflict(self) -> bool:
        """More than one simulator publishes /clock (see the module doc)."""
        now = time.monotonic()
        return sum(now - d <= CONFLICT_WINDOW_S for d in self._drops) >= CONFLICT_DROPS

    @property
    def silent_s(self) -> float:
        """Wall seconds since the last /clock (inf before any), this node's stops left out."""
        now = time.monotonic()
        self._woke(now)
        return float('inf') if self._wall is None else now - self._wall

    def describe(self) -> str:
        """'' while alive, else why not (names the simulator)."""
        if self.alive:
            return ''
        if self.conflict:
            lo, hi = self._span
            return (f'two simulators: {CLOCK_TOPIC} comes from more than one publisher '
                    f'(its time jumps between t={lo:.3f} s and t={hi:.3f} s); stop one, or '
                    'give each bench its own ROS_DOMAIN_ID')
        if self._wall is None:
            return f'no simulator: no {CLOCK_TOPIC} from /{SIM_NODE} yet'
        return (f'simulator silent: no {CLOCK_TOPIC} from /{SIM_NODE} for '
                f'{self.silent_s:.1f} s (last t={self.sim_time:.3f} s)')

    def _woke(self, now: float) -> None:
        """Leave out of the silence the time this node itself did not run (module doc)."""
        gap = now - self._awake
        self._awake = now
        if gap > SELF_STALL_S and self._wall is not None:
            self._wall = min(now, self._wall + gap - CHECK_PERIOD_S)

    def _on_msg(self, msg: ClockMsg, info) -> None:
        ns = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec
        old = self.sim_time_ns
        now = time.monotonic()
        self._woke(now)
        silent = old is not None and self.silent_s > self.timeout_s
        seq = info['publication_sequence_number']
        if seq is not None and self._seq is not None and seq <= self._seq:
            self._drops = [d for d in self._drops if now - d <= CONFLICT_WINDOW_S] + [now]
            if len(self._drops) == 1:
                self._span = (math.inf, -math.inf)
            self._span = (min(self._span[0], ns * 1e-9, old * 1e-9),
                          max(self._span[1], ns * 1e-9, old * 1e-9))
        self._seq = seq
        self.sim_time_ns, self.sim_time = ns, ns * 1e-9
        self._wall = now
        if self.conflict:           # neither clock is the simulator's: no restarts
            self._was_conflict = True
            self._check()
            return
        # the one left after a conflict is a new simulator to every node
        if old is not None and (ns < old or silent or self._was_conflict):
            self._was_conflict = False
            self.restarts += 1
            if self._on_restart is not None:
                self._on_restart(old * 1e-9, ns * 1e-9)
        self._check()
        if self._on_clock is not None:
            self._on_clock(self.sim_time)

    def _check(self) -> None:
        self._woke(time.monotonic())
        alive = self.alive
        if alive != self._alive:
            self._alive = alive
            if self._on_alive is not None:
                self._on_alive(alive)
