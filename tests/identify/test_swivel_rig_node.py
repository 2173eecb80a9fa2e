"""`ros2 run caster_sim swivel_rig_node` on real DDS.

REP-145 Imu in its own frame, every sample, the release service, the recorded geometry,
validated parameters.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import DurabilityPolicy, QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu
from std_msgs.msg import String
from std_srvs.srv import Trigger

from caster_sim.physics.swivel_rig import RigParams, RigSimulator
from tests.integration._harness import NodeProcess, RosHelper, wait_until

G = 9.80665


def test_held_then_released_swing_on_dds(ros_env):
    params = {'real_time_factor': 5.0, 'release_angle': 0.5, 'c_A': 0.02,
              'mu_theta': 0.004, 'accel_noise_std': 0.01, 'noise_seed': 5,
              'wait_for_subscribers': 1}
    with NodeProcess('caster_sim', 'swivel_rig_node', params=params, env=ros_env), \
            RosHelper('test_swivel_rig') as ros:
        imu = ros.record('/swivel_rig/imu', Imu)
        diag = ros.record('/diagnostics', DiagnosticArray, qos=100, raw=False)
        clock = ros.record('/clock', Clock, qos=10)
        geo = ros.record('/swivel_rig/geometry', String, qos=QoSProfile(
            depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL), raw=False)
        imu.wait_for_count(300, timeout=60)
        ros.wait_for_service(Trigger, '/swivel_rig/release')
        res = ros.call(Trigger, '/swivel_rig/release')
        assert res.success and 'released at t=' in res.message, res.message
        t_rel = float(res.message.split('t=')[1].split(' ')[0])

        def resting():
            for arr in diag.messages():
                for st in arr.status:
                    v = {kv.key: kv.value for kv in st.values}
                    if st.name == 'swivel_rig' and v.get('state') == 'resting':
                        return v
        status = wait_until(resting, 60, 'the pendulum resting')
        t_rest = float(status['rest_at_s'])
        wait_until(lambda: imu.last() and imu.last().header.stamp.sec >= t_rest + 0.5, 30,
                   'samples after the stop')
        msgs = imu.messages()
        geometry = json.loads(geo.wait_for(lambda m: True, 10).data)
        assert clock.count > 0

    t = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in msgs])
    assert np.allclose(np.diff(t), 1e-3, atol=1e-9)           # every sample, in order
    m0 = msgs[0]
    assert m0.header.frame_id == 'swivel_rig_pendulum'
    assert m0.orientation_covariance[0] == -1.0
    assert m0.linear_acceleration_covariance[0] == pytest.approx(1e-4)
    acc = np.array([[m.linear_acceleration.x, m.linear_acceleration.y,
                     m.linear_acceleration.z] for m in msgs])
    held = t <= t_rel + 1e-9       # the reply prints t to the microsecond
    # held at the release angle: gravity only, +g along the pendulum (REP-145), with noise
    np.testing.assert_allclose(acc[held].mean(axis=0),
                               [-G * math.sin(0.5), 0.0, G * math.cos(0.5)], atol=3e-3)
    assert acc[held, 0].std() == pytest.approx(0.01, rel=0.2)
    # the swing is the rig model's, from the release on (noise aside)
    sim = RigSimulator(RigParams(release_angle=0.5, c_A=0.02, mu_theta=0.004), t0=t_rel)
    sim.release()
    model = sim.advance(t[~held])
    assert np.abs(acc[~held] - model.accel).max() < 0.07      # 7 noise std
    assert status['turns'] == str(sim.turns)
    assert t_rest == pytest.approx(sim.t_rest, abs=1e-6)
    assert geometry == pytest.approx({k: getattr(RigParams(release_angle=0.5), k)
                                      for k in geometry})
    assert 'c_A' not in geometry and 'mu_theta' not in geometry


def test_bad_parameters_are_refused(ros_env):
    node = NodeProcess('caster_sim', 'swivel_rig_node', params={'r_s': 0.0}, env=ros_env,
                       check_exit=False).start()
    assert node.wait_exit(60) == 2
    assert 'r_s=0' in node.output and 'allowed range' in node.output, node.output
    with NodeProcess('caster_sim', 'swivel_rig_node', env=ros_env), \
            RosHelper('test_swivel_rig_params') as ros:
        ros.wait_for_service(Trigger, '/swivel_rig/release')
        bad = ros.set_parameter('/swivel_rig', 'm_P', -1.0)
        assert not bad.successful and 'm_P' in bad.reason
        ok = ros.set_parameter('/swivel_rig', 'release_angle', 3)   # a whole number
        assert ok.successful, ok.reason
        assert ros.get_parameters('/swivel_rig', ['release_angle']) == {'release_angle': 3.0}
