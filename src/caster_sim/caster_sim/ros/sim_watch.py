"""Whether the simulator runs, and its clock: one watch for every node but the simulator.

The simulator publishes ``/clock`` on every tick of its 100 Hz wall-clock timer, also while
it holds for subscribers or has diverged, so silence on ``/clock`` means no simulator.
:class:`SimulatorWatch` subscribes ``/clock`` and records the last value and the steady
(wall) time it arrived: :attr:`alive` is a ``/clock`` within :data:`ALIVE_TIMEOUT_S` wall
seconds; a ``/clock`` that goes back, or that comes after the simulator fell silent, is a
restarted simulator (``on_restart``: a new simulator can be well past the old one's time
by the time its first ``/clock`` gets through discovery, so the sequence numbers decide;
one that only stalled goes on as the same simulator). A steady timer notices the
simulator falling silent without any message (``on_alive``). Silence is counted in the
watching node's own running time: a node that was itself stopped (SIGSTOP: more than
:data:`SELF_STALL_S` without a callback, its process using next to no CPU meanwhile) does
not take the time it missed for the simulator's silence, nor the /clock that follows for
a restart (:meth:`RunSplitter.slept`).

Which simulator a ``/clock`` comes from is the bench's one rule
(:class:`caster_sim.ros.runs.RunSplitter`, the same the detector, the recorder and the
analysis of a bag split their streams with): each writer numbers its messages (the DDS
publication sequence number) and its time never goes back, so a message that continues
no run seen so far is a new simulator (a restart), and a run that publishes after a newer
one began, while that one still publishes, is a second simulator at once (a second
``sim_node`` started by mistake, or another user's bench on the same ``ROS_DOMAIN_ID``).
While that lasts (:data:`caster_sim.ros.runs.CONFLICT_S` after the last interleaving
message), :attr:`alive` is False and :meth:`describe` says so: no node takes either clock
for the simulator's, and the pendulum refuses to fire. :attr:`runs` holds the runs (the
detector counts the end of each run's samples against its last ``/clock``).

:func:`default_to_sim_time` makes a node run on the simulator's clock unless the user gave
``use_sim_time`` explicitly (``-p use_sim_time:=false`` keeps the wall clock).
"""

from __future__ import annotations

import time
from typing import Callable, Optional

from rclpy.clock import Clock, ClockType
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg

from .contract import CLOCK_READER_QOS, CLOCK_TOPIC, SIM_NODE
from .runs import RunSplitter

ALIVE_TIMEOUT_S = 1.0      # wall seconds without /clock after which the simulator is gone
CHECK_PERIOD_S = 0.1       # wall period of the silence check
SELF_STALL_S = 0.5         # no callback of the watch for this long: this node was stopped
# ... if its process used less CPU than this share of that time meanwhile (stopped, not
# busy: a node whose executor waits behind its own threads on a loaded machine still runs,
# and the silence it sees is the simulator's)
STOPPED_CPU_SHARE = 0.02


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
        on_restart: ``on_restart(t_old_s, t_new_s)`` when /clock comes from a new simulator
            (or from the one left after two published at once).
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
        self.runs = RunSplitter(strict=False)   # a /clock may repeat its time
        self._was_conflict = False
        self._awake = time.monotonic()           # steady time of the last callback
        self._awake_cpu = time.process_time()    # and the process's CPU time then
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
        return self.runs.conflict(time.time_ns())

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
            a, b = (self.runs.get(i).last_stamp * 1e-9 for i in self.runs.interleaved_runs)
            lo, hi = min(a, b), max(a, b)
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
        cpu = time.process_time()
        used = cpu - self._awake_cpu
        self._awake, self._awake_cpu = now, cpu
        if gap > SELF_STALL_S and used < STOPPED_CPU_SHARE * gap:
            wall_ns = time.time_ns()
            self.runs.slept(wall_ns - round(gap * 1e9), wall_ns)   # nor a restart
            if self._wall is not None:
                self._wall = min(now, self._wall + gap - CHECK_PERIOD_S)

    def _on_msg(self, msg: ClockMsg, info) -> None:
        ns = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec
        old = self.sim_time_ns
        now = time.monotonic()
        self._woke(now)
        before = self.runs.newest
        run = int(self.runs.feed([info['publication_sequence_number'] or 0], [ns],
                                 [info.get('source_timestamp') or time.time_ns()])[0])
        self.sim_time_ns, self.sim_time = ns, ns * 1e-9
        self._wall = now
        if self.conflict:           # neither clock is the simulator's: no restarts
            self._was_conflict = True
            self._check()
            return
        # a new run, or the one left after a conflict: a new simulator to every node
        new = before is not None and run == self.runs.newest.index and self.runs.newest \
            is not before
        if old is not None and (new or self._was_conflict):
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
