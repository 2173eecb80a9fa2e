"""Benchmark (prints its figures): memory of the /caster/imu publisher, QoS variants.

Transient local against volatile, and whether a volatile and a late transient-local
reader match.

    python tests/integration/imu_qos_memory.py      # in a sourced workspace, own domain

Each variant runs in a fresh process: a publisher with the contract's Imu QoS (reliable,
keep_last 10000, transient local) or the same QoS volatile, a volatile reader that
counts what it gets, 15,000 Imu messages (one and a half histories) published as the
simulator does (serialized bytes), then a transient-local reader that joins late and
counts the history it receives. The publisher process's resident memory is read from
/proc before and after publishing.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

N_MSGS = 15000


def _rss_kb() -> int:
    with open('/proc/self/status') as f:
        for line in f:
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    return -1


def _variant(latched: bool) -> dict:
    import rclpy
    from rclpy.qos import DurabilityPolicy
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Imu
    import threading

    from caster_sim.ros.contract import IMU_LIVE_QOS, IMU_QOS, IMU_TOPIC

    rclpy.init()
    pub_node = rclpy.create_node('qos_bench_pub')
    sub_node = rclpy.create_node('qos_bench_sub')
    qos = IMU_QOS if latched else IMU_LIVE_QOS
    assert (qos.durability == DurabilityPolicy.TRANSIENT_LOCAL) == latched
    pub = pub_node.create_publisher(Imu, IMU_TOPIC, qos)
    live_sub = sub_node.create_subscription(Imu, IMU_TOPIC, lambda m: None, IMU_LIVE_QOS,
                                            raw=True)
    live = [0]
    stop = threading.Event()

    def drain(sub, counter):     # takes what is queued, as the detector and recorder do
        while not stop.is_set():
            with sub.handle:
                while sub.handle.take_message(Imu, True) is not None:
                    counter[0] += 1
            time.sleep(0.001)
    threading.Thread(target=drain, args=(live_sub, live), daemon=True).start()
    deadline = time.monotonic() + 30
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    msg = Imu()
    msg.header.frame_id = 'swivel_link'
    before = _rss_kb()
    for k in range(N_MSGS):
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 1_000_000, 10**9)
        pub.publish(serialize_message(msg))
        if k % 50 == 49:
            time.sleep(0.01)             # about 5 kHz, as the simulator at rtf 5
    time.sleep(1.0)
    after = _rss_kb()
    late_node = rclpy.create_node('qos_bench_late')
    late_sub = late_node.create_subscription(Imu, IMU_TOPIC, lambda m: None, IMU_QOS,
                                             raw=True)
    late = [0]
    threading.Thread(target=drain, args=(late_sub, late), daemon=True).start()
    time.sleep(10.0)
    stop.set()
    out = {'durability': 'transient_local' if latched else 'volatile',
           'rss_before_kb': before, 'rss_after_kb': after, 'growth_kb': after - before,
           'volatile_reader_received': live[0], 'late_reader_received': late[0]}
    rclpy.try_shutdown()
    return out


def main() -> int:
    if len(sys.argv) > 1:
        print(json.dumps(_variant(sys.argv[1] == 'latched')))
        return 0
    rows = []
    for variant in ('volatile', 'latched'):
        r = subprocess.run([sys.executable, __file__, variant], capture_output=True,
                           text=True, env=os.environ, timeout=120)
        rows.append(json.loads(r.stdout.strip().splitlines()[-1]))
    for row in rows:
        print(f"{row['durability']:>16}: publisher RSS +{row['growth_kb'] / 1024:.1f} MiB "
              f"({row['rss_before_kb'] / 1024:.1f} -> {row['rss_after_kb'] / 1024:.1f} MiB) "
              f"for {N_MSGS} Imu; volatile reader got {row['volatile_reader_received']}, "
              f"late transient-local reader got {row['late_reader_received']}")
    ratio = rows[1]['growth_kb'] / max(rows[0]['growth_kb'], 1)
    print(f'memory growth transient local / volatile: {ratio:.2f}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
