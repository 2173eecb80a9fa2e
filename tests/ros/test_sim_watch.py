"""SimulatorWatch counts silence in its own node's running time (a stopped watcher).

A recorder stopped with SIGSTOP for a few seconds and resumed said "simulator silent" (and
a pendulum re-armed for a "restart") although the simulator had run on all along. The
watch is driven here by hand: its callbacks with a clock the test sets (no DDS).
"""

from __future__ import annotations

import pytest
from rosgraph_msgs.msg import Clock as ClockMsg

from caster_sim.ros import sim_watch
from caster_sim.ros.sim_watch import SimulatorWatch


class _Node:
    def create_subscription(self, *args, **kwargs):
        return None

    def create_timer(self, *args, **kwargs):
        return None


class _Wall:
    def __init__(self):
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def watch(monkeypatch):
    wall = _Wall()
    monkeypatch.setattr(sim_watch.time, 'monotonic', wall)
    events = []
    w = SimulatorWatch(_Node(), on_restart=lambda a, b: events.append(('restart', a, b)),
                       on_alive=lambda alive: events.append(('alive', alive)))
    seq = [0]

    def clock(t_s: float) -> None:
        seq[0] += 1
        msg = ClockMsg()
        msg.clock.sec, msg.clock.nanosec = divmod(round(t_s * 1e9), 1_000_000_000)
        w._on_msg(msg, {'publication_sequence_number': seq[0]})

    def run(seconds: float, t_sim: float) -> float:
        """Run the simulator and the watch both: /clock and checks every 10 ms."""
        for _ in range(round(seconds / 0.01)):
            wall.t += 0.01
            t_sim += 0.01
            clock(t_sim)
            w._check()
        return t_sim
    return w, wall, events, clock, run


@pytest.mark.parametrize('first', ('check', 'clock', 'another callback'))
def test_a_watcher_that_was_stopped_takes_no_silence_and_no_restart(watch, first):
    w, wall, events, clock, run = watch
    t = run(2.0, 0.0)
    assert events == [('alive', True)]
    wall.t += 5.0                       # SIGSTOP for 5 s; the simulator ran on meanwhile
    if first == 'check':
        w._check()
    if first != 'clock':                # e.g. the node's status timer runs first
        assert w.alive and w.silent_s < 1.0, w.describe()
    clock(t + 5.0)                      # the next /clock, 5 s on: no restart
    w._check()
    run(1.0, t + 5.0)
    assert w.alive and events == [('alive', True)], events


def test_a_simulator_that_stops_is_still_noticed_after_a_stall(watch):
    w, wall, events, clock, run = watch
    t = run(1.0, 0.0)
    wall.t += 3.0                       # this node stalled ...
    w._check()
    assert w.alive
    for _ in range(15):                 # ... and then the simulator is silent, for real
        wall.t += 0.1
        w._check()
    assert not w.alive and 'simulator silent' in w.describe()
    assert events == [('alive', True), ('alive', False)]
    clock(t + 10.0)                     # comes back after a silence: a restart
    assert ('restart', pytest.approx(t), pytest.approx(t + 10.0)) in events
