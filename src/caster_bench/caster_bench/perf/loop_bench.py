"""Benchmark of the closed swivel loop on DDS: ``python3 -m caster_bench.perf.loop_bench``.

Starts sim_node (case 1, 2 m/s) and swivel_damper_node as separate processes (as ``ros2
run`` does) and records ``/caster/imu`` here, for ``--duration`` simulated seconds, in
three runs side by side: ``lockstep`` at 1 kHz control with no loop delay (each period
waits for the command of its own start: one DDS round trip per period), ``free_running``
with the default loop delay of one control period (a command acts one period after its
sample, as a digital controller's output does: one round trip in flight; what users run),
and the baseline, free running with no controller at all (the simulator never waits), at
the same requested pace. Prints, per run, the real-time factor reached (simulated span /
wall span of the received samples), the samples received against every stamp from the
first to the last (lost = missing or doubled), the missed and late commands, the loop
latency and the machine's load average. Exit code 1 unless both runs with the damper lost
no sample and missed no command.
"""

from __future__ import annotations

import json
import os
import sys
import threading
import time

NODE_SIM = 'caster_sim'


def _run(mode: str, loop_delay_s: float, damper: bool, duration: float, rtf: float,
         gain: float) -> dict:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Imu
    from std_msgs.msg import Float64

    from caster_sim.ros.cdr import header_stamp_ns
    from caster_sim.ros.contract import SPEED_QOS, SPEED_TOPIC
    from caster_sim.ros.loop_port import DirectTake
    from ..bench.definition import NodeProcess
    from ..bench.processes import Bench

    nodes = [NodeProcess('caster_sim', 'sim_node', NODE_SIM, (), {
                 'loop_mode': mode, 'real_time_factor': rtf,
                 'wait_for_subscribers': 1 + damper, 'control_rate_hz': 1000,
                 'imu_rate_hz': 1000, 'command_timeout_s': 1.0,
                 'loop_delay_s': loop_delay_s})]
    if damper:
        nodes.append(NodeProcess('caster_bench', 'swivel_damper_node', 'swivel_damper', (),
                                 {'gain': gain}))
    n_want = int(round(duration * 1000))
    stamps: list[tuple[int, float]] = []
    diag: dict[str, str] = {}
    done = threading.Event()
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('loop_bench', context=ctx)
    # the Imu reader takes its messages itself (no executor): a reader that costs a
    # third of a core per kHz would slow the very loop it measures on two cores
    reader = rclpy.create_node('loop_bench_imu', context=ctx)

    def on_imu(raw):
        stamps.append((header_stamp_ns(raw), time.monotonic()))
        if len(stamps) >= n_want:
            done.set()

    def on_diag(arr):
        for st in arr.status:
            if st.name == NODE_SIM:
                diag.clear()
                diag.update({kv.key: kv.value for kv in st.values})

    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                     reliability=ReliabilityPolicy.RELIABLE)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    spin = threading.Thread(target=executor.spin, daemon=True)

    def read(take):
        while not done.is_set() and ctx.ok():
            take(0.05)
    imu_thread = None
    try:
        with Bench(nodes, output=open('/dev/null', 'w')) as bench:
            speed = node.create_publisher(Float64, SPEED_TOPIC, SPEED_QOS)
            spin.start()
            deadline = time.monotonic() + 60.0
            while speed.get_subscription_count() < 1 and time.monotonic() < deadline:
                time.sleep(0.05)
            speed.publish(Float64(data=2.0))
            time.sleep(0.3)
            node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, 100)
            sub = reader.create_subscription(Imu, '/caster/imu', on_imu, qos, raw=True)
            imu_thread = threading.Thread(target=read, args=(DirectTake(reader, sub,
                                                                        on_imu).take,))
            imu_thread.start()
            ok = done.wait(timeout=60.0 + 20.0 * duration)
            time.sleep(1.2)                 # one more /diagnostics after the window
            bench.check()
    finally:
        done.set()
        if imu_thread is not None:
            imu_thread.join(5.0)
        executor.shutdown(timeout_sec=5.0)
        if spin.is_alive():
            spin.join(5.0)               # a spinning thread at exit aborts the interpreter
        node.destroy_node()
        reader.destroy_node()
        rclpy.try_shutdown(context=ctx)
    if not ok or len(stamps) < 2:
        raise RuntimeError(f'{mode}: only {len(stamps)} of {n_want} samples arrived')
    window = stamps[:n_want]
    wall = window[-1][1] - window[0][1]
    # every sample from the first (1 ms) to the last received, each once
    want = list(range(1_000_000, window[-1][0] + 1, 1_000_000))
    got = sorted({t for t, _ in window})
    lost = len(set(want) - set(got)) + (len(window) - len(got))
    return {
        'loop_mode': mode, 'loop_delay_s': loop_delay_s, 'controller': damper,
        'load_average_1min': os.getloadavg()[0],
        'requested_real_time_factor': rtf,
        'real_time_factor': (window[-1][0] - window[0][0]) * 1e-9 / wall,
        'samples_received': len(window), 'samples_expected': len(want),
        'samples_lost': lost,
        'commands_missed': int(diag.get('commands_missed', '-1')),
        'commands_ignored': int(diag.get('commands_ignored', '-1')),
        'commands_late': int(diag.get('commands_late', '-1')),
        'loop_latency_mean_s': float(diag.get('loop_latency_mean_s', 'nan')),
        'loop_latency_max_s': float(diag.get('loop_latency_max_s', 'nan')),
    }


def main(argv=None) -> int:
    """Run the three loops and print the figures; 1 unless lockstep lost or missed."""
    from ..cli._common import Parser
    p = Parser(prog='python3 -m caster_bench.perf.loop_bench',
               description=__doc__.split('\n\n')[0])
    p.add_argument('--duration', type=float, default=10.0, metavar='S',
                   help='simulated seconds recorded per run (default 10)')
    p.add_argument('--real-time-factor', type=float, default=4.0, metavar='F',
                   help='pace requested from the simulator (default 4, as run --bench; '
                        'lockstep goes at most as fast as its loop)')
    p.add_argument('--gain', type=float, default=0.01, metavar='G',
                   help='damper gain [N m s/rad] (default 0.01)')
    p.add_argument('--json', action='store_true', help='print the figures as JSON')
    a = p.parse_args(argv)
    if not 0.5 <= a.duration <= 600.0:
        p.error(f'--duration {a.duration:g} s is outside [0.5, 600] s')
    if not 0.0 < a.real_time_factor <= 100.0:
        p.error(f'--real-time-factor {a.real_time_factor:g} is outside (0, 100]')
    if not 0.0 <= a.gain <= 100.0:
        p.error(f'--gain {a.gain:g} N m s/rad is outside [0, 100]')
    runs = [_run(m, d, c, a.duration, a.real_time_factor, a.gain)
            for m, d, c in (('lockstep', 0.0, True), ('free_running', 1e-3, True),
                            ('free_running', 1e-3, False))]
    lock, piped, free = runs
    ratio = lock['real_time_factor'] / free['real_time_factor']
    if a.json:
        print(json.dumps({'runs': runs, 'lockstep_over_free_running': ratio}, indent=2))
    else:
        for r in runs:
            who = (f"loop delay {r['loop_delay_s'] * 1e3:g} ms" if r['controller']
                   else 'no controller')
            print(f"{r['loop_mode']:>12} ({who}, load "
                  f"{r['load_average_1min']:.1f}): real_time_factor "
                  f"{r['real_time_factor']:.2f} "
                  f"(requested {r['requested_real_time_factor']:g}), samples "
                  f"{r['samples_received']} of {r['samples_expected']} "
                  f"({r['samples_lost']} lost), commands missed {r['commands_missed']}, "
                  f"late {r['commands_late']}, ignored {r['commands_ignored']}, loop "
                  f"latency mean {r['loop_latency_mean_s'] * 1e3:.2f} ms, max "
                  f"{r['loop_latency_max_s'] * 1e3:.2f} ms")
        print(f'lockstep / no controller real-time factor: {ratio:.2f}; target lockstep '
              f">= 1: {'met' if lock['real_time_factor'] >= 1.0 else 'NOT met'}")
    good = all(r['samples_lost'] == 0 and r['commands_missed'] == 0 for r in (lock, piped))
    return 0 if good else 1


if __name__ == '__main__':
    sys.exit(main())
