"""A recorder started after the simulator (real sim_node, real DDS) reports every loss.

The loss it reports is every sample missing from the bag, counted independently with
rosbags. The simulator publishes sample k at the stamp k * dt (k = 1, 2, ...) and, after
each chunk, /clock = the stamp of its last published sample. So the samples it published
up to its last /clock are k = 1 .. last_clock / dt, and those not in the bag are missing
-- before the recorder started, in gaps, and after the last one received.
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from caster_sim.ros.contract import IMU_QOS
from caster_bench.bag import metadata as md
from tests.bag._helpers import custom_loss
from tests.integration._harness import NodeProcess

TS = get_typestore(Stores.ROS2_JAZZY)
DT_NS = 1_000_000          # imu_rate_hz 1000 (the default)


def stamps_and_clock(bag):
    imu, clock = [], []
    with AnyReader([Path(bag)], default_typestore=TS) as r:
        for c, _t, raw in r.messages():
            m = r.deserialize(raw, c.msgtype)
            if c.topic == '/caster/imu':
                imu.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)
            elif c.topic == '/clock':
                clock.append(m.clock.sec * 10**9 + m.clock.nanosec)
    return imu, clock


def test_late_recorder_reports_every_missing_sample(start_recorder, tmp_path, ros_env):
    # a real-time factor of 5 for 3 s: 15,000 samples before the recorder, more than a
    # transient-local history of 10 s would keep
    with NodeProcess('caster_sim', 'sim_node', params={'real_time_factor': 5.0},
                     env=ros_env) as sim:
        sim.wait_for_output(r'caster_sim: case')
        time.sleep(3.0)
        rec = start_recorder(f'output_dir:={tmp_path}', 'bag_name:=late',
                             'topics:=[/caster/imu, /clock]')
        assert rec.wait_for('recording /caster/imu', 30), rec.output
        time.sleep(3.0)
    # the simulator has stopped: its last /clock is the stamp of its last sample
    time.sleep(0.5)
    assert rec.stop(signal.SIGINT) == 0, rec.output
    bag = tmp_path / 'late'
    imu, clock = stamps_and_clock(bag)
    assert imu and clock and all(s % DT_NS == 0 for s in imu)
    published = max(clock) // DT_NS
    assert clock[-1] == max(clock) and max(imu) <= clock[-1]
    missing = published - len(set(imu))
    loss = custom_loss(bag)['/caster/imu']
    print(f'\nlate recorder: the simulator published {published} samples, the bag holds '
          f'{len(set(imu))}, {missing} missing (counted from the stamps); the recorder '
          f"reports {loss['lost']} ({loss['at_start']} before its first, {loss['in_gaps']} "
          f"in gaps, {loss['at_end']} after its last)")
    assert missing > 0
    assert loss['lost'] == missing, loss
    assert loss['at_start'] == min(imu) // DT_NS - 1
    text = md.read(str(bag))['custom_data']['caster_bench.imu_loss']
    assert text.startswith(f'/caster/imu: {missing} lost'), text
    assert f'Imu: /caster/imu: {missing} lost' in rec.output


def test_recorder_8_s_late_gets_the_whole_kept_history(start_recorder, tmp_path, ros_env):
    # real time for 8 s: 8,000 samples, within the 10,000 the simulator keeps; the default
    # queue_depth must take them all (a depth of 5000 kept only the newest 5000)
    with NodeProcess('caster_sim', 'sim_node', env=ros_env) as sim:
        sim.wait_for_output(r'caster_sim: case')
        time.sleep(8.0)
        rec = start_recorder(f'output_dir:={tmp_path}', 'bag_name:=late8',
                             'topics:=[/caster/imu, /clock]')
        assert rec.wait_for('recording /caster/imu', 30), rec.output
        time.sleep(2.0)
        assert rec.stop(signal.SIGINT) == 0, rec.output
    imu, clock = stamps_and_clock(tmp_path / 'late8')
    stamps = sorted(set(imu))
    # What the simulator still kept when the recorder matched: its last IMU_QOS.depth
    # samples. The match is when the first /clock came (volatile: only live ones); under load
    # the recorder starts seconds after the 8 s, and the oldest samples are gone by then.
    k_match = min(clock) // DT_NS
    kept_from = max(1, k_match - IMU_QOS.depth + 1)
    print(f'\nlate recorder: matched at k={k_match}, {len(stamps)} samples from '
          f'k={stamps[0] // DT_NS} to k={stamps[-1] // DT_NS} (kept from k={kept_from})')
    assert k_match >= 8000                      # 8,000 or more samples of history to take
    # every kept sample (the Imu and /clock subscriptions match within half a second)
    assert stamps[0] // DT_NS <= kept_from + 500, f'first sample: k={stamps[0] // DT_NS}'
    assert len(stamps) == (stamps[-1] - stamps[0]) // DT_NS + 1 > 9000


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_stopped_simulator_leaves_a_provably_complete_bag(start_recorder, tmp_path, ros_env,
                                                          sig):
    # The simulator's last tick, its final /clock and the delivery of both come before it
    # exits: the recorder, stopped after it, proves the end and reports 0 lost.
    rec = start_recorder(f'output_dir:={tmp_path}', 'bag_name:=stop',
                         'topics:=[/caster/imu, /clock]')
    assert rec.wait_for('recording to', 30), rec.output
    sim = NodeProcess('caster_sim', 'sim_node', params={'real_time_factor': 3.0,
                                                        'wait_for_subscribers': 1},
                      env=ros_env).start()
    try:
        assert rec.wait_for('recording /caster/imu', 30), rec.output
        time.sleep(3.0)
        sim.proc.send_signal(sig)
        sim.assert_clean_exit(sim.wait_exit(20))
    finally:
        sim.stop()
    time.sleep(0.5)
    assert rec.stop(signal.SIGINT) == 0, rec.output
    bag = tmp_path / 'stop'
    imu, clock = stamps_and_clock(bag)
    last = max(clock) // DT_NS
    print(f'\nstopped simulator: last /clock k={last}, the bag holds {len(set(imu))} samples')
    assert clock[-1] == max(clock) and max(imu) == clock[-1]
    assert sorted(set(imu)) == [k * DT_NS for k in range(1, last + 1)]
    assert custom_loss(bag)['/caster/imu']['lost'] == 0
    assert 'Imu: /caster/imu: 0 lost' in rec.output, rec.output
