"""The five executables started by hand with no arguments, as a new user starts them.

Each node is resolved through the ament index exactly as ``ros2 run`` does and started
with the test's environment only (the recorder gets ``output_dir``/``bag_name`` so that it
writes into tmp_path). The test then does what the README tells a user to do: a
parameter call on /treadmill sets the speed, /pendulum/fire fires, the verdict comes on
/shimmy/verdict; case 1 (the default) decays at 0.3 m/s and shimmies at 2.5 m/s. Both
start orders run at the simulator's default real-time factor 1. The bag is read back with
``rosbags`` (independent of the recorder): it must hold every Imu sample from the first
one the simulator published, on the 1 ms grid, none missing.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from caster_sim.ros.contract import (
    DETECTOR_STATE_QOS, DETECTOR_STATE_TOPIC, FIRE_SERVICE, HIT_ACK_QOS, HIT_ACK_TOPIC,
    IMU_TOPIC, OUTCOME_DECAYED, OUTCOME_SHIMMY, PENDULUM_STATE_QOS, PENDULUM_STATE_TOPIC,
    STATE_TOPIC, TREADMILL_NODE, VERDICT_QOS, VERDICT_TOPIC, decode_ack, decode_detector_state,
    decode_pendulum_state, decode_verdict, roller_speed)
from tests.integration._harness import NodeProcess, RosHelper, tracebacks, wait_until

STARTUP_S = 120.0             # a loaded 2-core machine (setup.sh compiled the physics)
SAMPLE_NS = 1_000_000         # imu_rate_hz 1000, the default

SIM = ('caster_sim', 'sim_node')
TREADMILL = ('caster_bench', 'treadmill_node')
PENDULUM = ('caster_bench', 'pendulum_node')
DETECTOR = ('caster_bench', 'detector_node')
RECORDER = ('caster_bench', 'recorder_node')


def start(ros_env, exe, tmp_path=None) -> NodeProcess:
    params = {'output_dir': str(tmp_path), 'bag_name': 'bag'} if exe == RECORDER else None
    return NodeProcess(*exe, params=params, env=ros_env, check_exit=False).start()


def fire_until_applied(ros: RosHelper, acks, timeout: float = STARTUP_S):
    """Call /pendulum/fire until it succeeds (the bench may still be coming up); the ack.

    A refusal is a real answer (no simulator yet, nobody matched): try again a second
    later. The hit the reply says was applied is the last applied ack on the topic.
    """
    deadline = time.monotonic() + timeout
    while True:
        n = acks.count
        try:
            r = ros.call(Trigger, FIRE_SERVICE, timeout=10)
        except AssertionError as exc:
            # A reply sent before the service's reply writer matched this client is lost
            # (Fast DDS: "failed to send response"); seen on a first call at start-up.
            if 'no response' not in str(exc):
                raise
            r = Trigger.Response(success=False, message=str(exc))
        if r.success:
            acks.wait_for_count(n + 1, timeout=10)
            applied = [a for a in map(lambda m: decode_ack(m.data), acks.messages())
                       if a.applied]
            return applied[-1]
        assert time.monotonic() < deadline, f'/pendulum/fire kept refusing: {r.message}'
        time.sleep(1.0)


def verdict_for(verdicts, ack, timeout: float):
    return decode_verdict(verdicts.wait_for(
        lambda m: decode_verdict(m.data).hit_id == ack.hit_id, timeout=timeout,
        what=f'a verdict for hit {ack.hit_id:.0f}').data)


def set_speed_and_settle(ros: RosHelper, states, speed: float) -> None:
    r = ros.set_parameter(f'/{TREADMILL_NODE}', 'speed', speed)
    assert r.successful, r.reason
    states.wait_for_last(lambda m: roller_speed(m) == speed, timeout=60,
                         what=f'the simulator running the roller at {speed} m/s')


def wait_armed(ros: RosHelper, state_rec) -> None:
    state_rec.wait_for_last(lambda m: decode_pendulum_state(m.data).armed, timeout=60,
                            what='the pendulum armed')


def run_experiment(ros: RosHelper) -> list:
    """Speed 0.3 then 2.5 m/s, one fire each: the two verdicts."""
    verdicts = ros.record(VERDICT_TOPIC, Float64MultiArray, qos=VERDICT_QOS, raw=False)
    acks = ros.record(HIT_ACK_TOPIC, Float64MultiArray, qos=HIT_ACK_QOS, raw=False)
    pend = ros.record(PENDULUM_STATE_TOPIC, Float64MultiArray, qos=PENDULUM_STATE_QOS,
                      raw=False)
    states = ros.record(STATE_TOPIC, JointState, qos=QoSProfile(
        depth=100, reliability=ReliabilityPolicy.RELIABLE))
    ros.wait_for_service(Trigger, FIRE_SERVICE, timeout=STARTUP_S)
    # the detector hears the acks before the first fire (a volatile ack reaches only the
    # subscribers matched when it is sent): the pendulum's and the detector's
    wait_until(lambda: {'pendulum', 'shimmy_detector'} <= {
        i.node_name for i in ros.node.get_subscriptions_info_by_topic(HIT_ACK_TOPIC)},
        STARTUP_S, 'the pendulum and the detector subscribing the acks')
    # the detector says it is fed (a hit before its first Imu sample is not judged)
    detector = ros.record(DETECTOR_STATE_TOPIC, Float64MultiArray, qos=DETECTOR_STATE_QOS,
                          raw=False)
    out = []
    for speed, outcome, verdict_s in ((0.3, OUTCOME_DECAYED, 30), (2.5, OUTCOME_SHIMMY, 40)):
        set_speed_and_settle(ros, states, speed)
        wait_armed(ros, pend)
        detector.wait_for_last(lambda m: decode_detector_state(m.data).ready, timeout=60,
                               what=f'{DETECTOR_STATE_TOPIC} ready')
        ack = fire_until_applied(ros, acks)
        v = verdict_for(verdicts, ack, verdict_s)
        assert v.outcome == outcome and v.roller_speed == speed, v
        assert v.t_hit == ack.t_applied and v.imu_lost == 0, (v, ack)
        out.append(v)
    assert 0.2 <= out[0].delay < 2.0, out[0]
    assert abs(out[1].delay - 10.0) <= 1.5e-3, out[1]
    return out


def bag_imu_stamps(bag_dir) -> np.ndarray:
    """Header stamps [ns] of every /caster/imu message in the bag, read with rosbags."""
    from rosbags.highlevel import AnyReader
    stamps = []
    with AnyReader([bag_dir]) as reader:
        conns = [c for c in reader.connections if c.topic == IMU_TOPIC]
        assert conns, f'no {IMU_TOPIC} in {bag_dir}'
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            stamps.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
    return np.sort(np.asarray(stamps, dtype=np.int64))


def assert_every_sample(stamps: np.ndarray) -> None:
    """From the simulator's first sample (t = 1 ms) on the 1 ms grid, nothing missing."""
    assert stamps.size > 10_000, stamps.size
    assert stamps[0] == SAMPLE_NS, f'the bag starts at {stamps[0]} ns, not at the first sample'
    d = np.diff(stamps)
    missing = int(np.sum(np.rint(d / SAMPLE_NS) - 1))
    assert (d == SAMPLE_NS).all(), f'{missing} samples missing, {int((d == 0).sum())} doubled'


ORDERS = {
    'recorder_first': [RECORDER, SIM, TREADMILL, PENDULUM, DETECTOR],
    'simulator_first': [SIM, DETECTOR, PENDULUM, TREADMILL, RECORDER],
}


@pytest.mark.parametrize('order', sorted(ORDERS))
def test_plain_ros2_run_of_every_node_runs_the_papers_experiment(ros_env, tmp_path, order):
    procs = []
    try:
        for exe in ORDERS[order]:
            procs.append(start(ros_env, exe, tmp_path))
            time.sleep(1.0)                      # by hand, one shell after the other
        with RosHelper('new_user') as ros:
            run_experiment(ros)
    finally:
        for p in reversed(procs):                # the recorder finishes its bag on SIGINT
            if p.running:
                p.stop()
    for p in procs:
        assert p.returncode == 0 and not tracebacks(p.output), p.output
    assert_every_sample(bag_imu_stamps(tmp_path / 'bag'))
