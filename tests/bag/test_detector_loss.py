"""The detector's lost-sample count on real DDS.

A run-time change of the simulator's imu_rate_hz (1000 -> 10 Hz) is no loss (the stamp
spacing changes, the sequence numbers go on), and a detector started after the simulator
counts what came before its first sample in its run's total (published minus received:
the bench's one definition), and nothing more.
"""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import QoSProfile, ReliabilityPolicy

from tests.integration._harness import NodeProcess, RosHelper

QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def latest(diag, key_ok, timeout=30.0, what=''):
    def ok(m):
        v = next(({kv.key: kv.value for kv in s.values} for s in m.status
                  if s.name == 'shimmy_detector'), None)
        return v is not None and key_ok(v)
    m = diag.wait_for(ok, timeout, what)
    return next({kv.key: kv.value for kv in s.values} for s in m.status
                if s.name == 'shimmy_detector')


def test_rate_change_is_no_loss_and_a_late_start_is(ros_env):
    with RosHelper('detector_loss_test') as ros:
        diag = ros.record('/diagnostics', DiagnosticArray, qos=QOS)
        with NodeProcess('caster_sim', 'sim_node', params={'real_time_factor': 4.0,
                                                           'state_rate_hz': 10},
                         env=ros_env) as sim:
            sim.wait_for_output(r'caster_sim: case')
            time.sleep(1.0)          # the detector comes later: it misses the first samples
            with NodeProcess('caster_bench', 'detector_node', env=ros_env):
                v = latest(diag, lambda v: int(v['imu_received']) > 3000, 60,
                           'the detector received 3000 samples')
                first = round(float(v['first_imu_stamp_s']) * 1000)
                # what came before its first sample (1 kHz: sample k at k ms): the run's
                # start, its samples missing for this detector
                late = first - 1
                assert late > 0 and v['imu_lost'] == str(late), v
                res = ros.set_parameter('/caster_sim', 'imu_rate_hz', 10)
                assert res.successful, res.reason
                v0 = latest(diag, lambda x: int(x['imu_received']) > int(v['imu_received']),
                            30, 'a status after the change')
                t0 = float(v0['last_imu_stamp_s'])
                # 6 simulated s later: at 10 Hz about 60 samples (1 kHz would be 6000)
                v = latest(diag, lambda x: float(x['last_imu_stamp_s']) > t0 + 6.0, 30,
                           'the detector 6 s into the 10 Hz stream')
                at_10_hz = int(v['imu_received']) - int(v0['imu_received'])
                assert 50 <= at_10_hz < 1000, (v0, v)
                print(f'\ndetector: started late, {late} samples before its first (first '
                      f'stamp {first} ms); after imu_rate_hz 1000 -> 10: imu_lost '
                      f"{v['imu_lost']}, {at_10_hz} samples received in 6 simulated s")
                assert v['imu_lost'] == str(late), v
