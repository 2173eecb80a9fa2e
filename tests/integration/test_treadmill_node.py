"""/treadmill on real DDS: the real `treadmill_node` executable, with its defaults.

The test is the simulator: it publishes /clock in steps of one publish period and the
roller speed the simulator runs at on /caster/state, and after each step waits for the
treadmill's message of that tick, so every received speed is known at its exact simulated
time. The ramp toward a set point must then have exactly the bounded acceleration;
rejected set points must leave everything as it was; a restarted treadmill or simulator
must never step the roller.
"""

from __future__ import annotations

import math
import os

from ament_index_python.packages import get_package_prefix
import numpy as np
import pytest
from builtin_interfaces.msg import Time
from rcl_interfaces.srv import DescribeParameters
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from caster_sim.ros.contract import STATE_NAMES, STATE_TOPIC

from tests.integration._harness import NodeProcess, RosHelper, STARTUP_TIMEOUT_S, wait_until

NODE = '/treadmill'
ACCEL = 2.0           # m/s^2
RATE = 100.0          # Hz
STEP_NS = int(1e9 / RATE)


class SimClock:
    """Drives /clock one publish period at a time and pairs each speed with its time."""

    def __init__(self, ros: RosHelper, t0_s: float = 100.0, roller: float = 0.0):
        self.ros = ros
        self.t_ns = int(t0_s * 1e9)
        self.roller = roller        # the speed the simulator reports on /caster/state
        self.speed = ros.record('/treadmill/speed', Float64, qos=100, raw=False)
        self.samples: list[tuple[float, float]] = []

    def restart(self, t0_s: float = 0.0, roller: float = 0.0) -> None:
        """Play a new simulator: /clock goes back to t0_s [s], the roller at ``roller`` [m/s]."""
        self.t_ns = int(t0_s * 1e9)
        self.roller = roller

    def tick(self) -> float:
        """Advance /clock by one period; the speed the treadmill publishes at that time."""
        n = self.speed.count
        self.t_ns += STEP_NS
        msg = Clock(clock=Time(sec=self.t_ns // 10**9, nanosec=self.t_ns % 10**9))
        # /clock is best effort for its subscribers (rclpy's TimeSource): a message can be
        # lost, e.g. the first ones before discovery completed on the node's side. Sending
        # the same time again is harmless (no time jump, no extra tick).
        state = JointState(name=list(STATE_NAMES), position=[0.0] * 4,
                           velocity=[0.0, 0.0, math.nan, self.roller], effort=[0.0] * 4)
        for _ in range(25):
            # the treadmill takes the simulator's speed once before its first message
            self.ros.publish(STATE_TOPIC, state, qos=10)
            self.ros.publish('/clock', msg, qos=10)
            try:
                self.speed.wait_for_count(n + 1, timeout=0.2)
                break
            except AssertionError:
                continue
        self.speed.wait_for_count(n + 1, timeout=0.1)
        v = self.speed.messages(self.speed.count - 1)[0].data
        self.roller = v              # as the simulator runs it
        self.samples.append((self.t_ns * 1e-9, v))
        return v

    def run(self, seconds: float) -> np.ndarray:
        start = len(self.samples)
        for _ in range(int(round(seconds * RATE))):
            self.tick()
        return np.array(self.samples[start:])


def start_treadmill(ros_env, **params) -> NodeProcess:
    return NodeProcess('caster_bench', 'treadmill_node', env=ros_env,
                       params={'acceleration': ACCEL, 'publish_rate_hz': RATE, **params})


def test_process_is_the_ament_index_executable(ros_env):
    expected = os.path.join(get_package_prefix('caster_bench'), 'lib', 'caster_bench',
                            'treadmill_node')
    with start_treadmill(ros_env) as tm, RosHelper('test_tm_resolve') as ros:
        assert tm.path == expected
        with open(f'/proc/{tm.proc.pid}/cmdline', 'rb') as f:
            assert expected.encode() in f.read().split(b'\0')
        wait_until(lambda: 'treadmill' in ros.node.get_node_names(), STARTUP_TIMEOUT_S,
                   'node /treadmill in the graph')


def test_speed_ramps_at_bounded_acceleration_and_bad_set_points_are_rejected(ros_env):
    with start_treadmill(ros_env, max_speed=5.0) as tm, RosHelper('test_treadmill') as ros:
        ros.wait_for_service(DescribeParameters, f'{NODE}/describe_parameters')
        clock = SimClock(ros)
        clock.speed.wait_for_publishers()
        assert clock.tick() == 0.0                 # at rest, set point 0

        # set point 2.5 m/s, as `ros2 param set /treadmill speed 2.5`
        r = ros.set_parameter(NODE, 'speed', 2.5)
        assert r.successful, r.reason
        up = clock.run(1.6)                      # 2.5 m/s at 2 m/s^2 takes 1.25 s
        t, v = up[:, 0], up[:, 1]
        ramp = (v > 0.0) & (v < 2.5)
        slope = np.diff(v) / np.diff(t)
        assert slope[ramp[1:] & ramp[:-1]] == pytest.approx(ACCEL, rel=1e-9)
        assert np.polyfit(t[ramp], v[ramp], 1)[0] == pytest.approx(ACCEL, rel=1e-6)
        assert slope.max() <= ACCEL * (1 + 1e-9)   # never faster than the bound
        assert v[-1] == 2.5 and (v[-20:] == 2.5).all()
        assert ramp.sum() == pytest.approx(2.5 / ACCEL * RATE, abs=1.5)

        # rejected: NaN, negative, above max_speed (5), above the model's 15 m/s, a string;
        # a max_speed below the set point. Each reason names the value; nothing changes.
        bad = [('speed', math.nan, 'nan'), ('speed', -1.0, '-1'), ('speed', 6.0, '6'),
               ('speed', 20.0, '20'), ('max_speed', 2.0, '2'), ('acceleration', 0.0, '0'),
               ('publish_rate_hz', -5.0, '-5')]
        for name, value, must_say in bad:
            r = ros.set_parameter(NODE, name, value)
            assert not r.successful, f'{name}={value} accepted'
            assert must_say in r.reason and name in r.reason, (name, value, r.reason)
        r = ros.set_parameter(NODE, 'speed', 'fast')
        assert not r.successful
        assert ros.get_parameters(NODE, ['speed', 'max_speed', 'acceleration']) == \
            {'speed': 2.5, 'max_speed': 5.0, 'acceleration': ACCEL}
        hold = clock.run(0.2)
        assert (hold[:, 1] == 2.5).all()         # the roller kept its speed

        # an integer set point works (ros2 param set sends 1 as an integer); ramps down
        r = ros.set_parameter(NODE, 'speed', 1)
        assert r.successful, r.reason
        assert ros.get_parameters(NODE, ['speed']) == {'speed': 1.0}
        down = clock.run(1.0)
        slope = np.diff(down[:, 1]) / np.diff(down[:, 0])
        falling = (down[1:, 1] > 1.0) & (down[:-1, 1] < 2.5)
        assert slope[falling] == pytest.approx(-ACCEL, rel=1e-9)
        assert down[-1, 1] == 1.0
    assert 'set point 2.5 m/s' in tm.output


def test_bad_startup_speed_stops_the_node(ros_env):
    proc = NodeProcess('caster_bench', 'treadmill_node', env=ros_env,
                       params={'speed': 9.0, 'max_speed': 5.0}, check_exit=False).start()
    assert proc.wait_exit() == 2, proc.output
    assert 'speed=9' in proc.output and 'max_speed=5' in proc.output


def test_restarts_keep_the_roller_where_it_is(ros_env):
    """A treadmill started without `speed` takes the simulator's roller speed as set point.

    No step; after a simulator restart (clock back, new simulator at rest) it ramps from
    the new simulator's speed, not from its own.
    """
    with start_treadmill(ros_env) as tm, RosHelper('test_tm_restart') as ros:
        ros.wait_for_service(DescribeParameters, f'{NODE}/describe_parameters')
        clock = SimClock(ros, t0_s=50.0, roller=2.0)     # a simulator already at 2 m/s
        clock.speed.wait_for_publishers()
        held = clock.run(0.3)
        assert (held[:, 1] == 2.0).all(), held[:5]
        assert ros.get_parameters(NODE, ['speed']) == {'speed': 2.0}

        clock.restart(t0_s=0.0, roller=0.0)              # a new simulator, at rest
        up = clock.run(0.5)
        assert up[0, 1] == 0.0, up[:3]
        assert np.diff(up[:, 1]) == pytest.approx(ACCEL / RATE, rel=1e-9)
    assert 'the simulator restarted' in tm.output
