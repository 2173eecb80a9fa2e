"""The bench's nodes come up in any order, and the detector and treadmill restart.

The detector and the treadmill can be restarted while the simulator runs (real
executables on real DDS).
"""

from __future__ import annotations

import os

import pytest

from caster_bench.bench.client import BenchClient, FireRefused
from caster_bench.bench.processes import config_dir
from tests.integration._harness import NodeProcess, tracebacks

# scheduled first (conftest.py): a group of a minute or more
pytestmark = pytest.mark.heavy

RTF = float(os.environ.get('CASTER_BENCH_TEST_RTF', '3.0'))
READY_S = 120.0


def _files() -> list[str]:
    return [os.path.join(config_dir(), 'defaults.yaml'), os.path.join(config_dir(), 'case1.yaml')]


def _node(ros_env, executable: str, name: str, **params) -> NodeProcess:
    return NodeProcess('caster_bench', executable, params={'use_sim_time': True, **params},
                       params_files=_files(), args=['-r', f'__node:={name}'], env=ros_env,
                       check_exit=False)


def _fire(bench: BenchClient) -> float:
    while True:
        try:
            return bench.fire()
        except FireRefused as exc:          # still re-arming from the last hit
            assert exc.t_ready is not None, exc.message
            bench.wait_sim_time(exc.t_ready + 1e-3, timeout=60)


def test_any_start_order_and_restarts_while_the_simulator_runs(ros_env):
    # The reverse of the bench's order: the simulator comes last.
    det = _node(ros_env, 'detector_node', 'shimmy_detector').start()
    pen = _node(ros_env, 'pendulum_node', 'pendulum', lead_time=0.5).start()
    tread = _node(ros_env, 'treadmill_node', 'treadmill').start()
    sim = NodeProcess('caster_sim', 'sim_node', params={'real_time_factor': RTF},
                      params_files=_files(), env=ros_env, check_exit=False).start()
    procs = [det, pen, tread, sim]
    try:
        with BenchClient() as bench:
            bench.wait_ready(READY_S)
            bench.set_speed(0.3)
            bench.wait_speed_settled(0.3, tol=1e-9, timeout=60)
            v1 = bench.wait_verdict(_fire(bench), timeout=60)
            assert not v1.shimmy, v1

            # Restart the detector and the treadmill; the simulator keeps running.
            t_before = bench.now()
            for p in (det, tread):
                assert p.stop() == 0, p.output
            assert sim.running and pen.running
            det = _node(ros_env, 'detector_node', 'shimmy_detector').start()
            tread = _node(ros_env, 'treadmill_node', 'treadmill').start()
            procs = [det, pen, tread, sim]
            # As a user of the client does after a restart: wait until the bench is ready
            # again (the new detector says on /shimmy_detector/state that it is fed), then
            # hit at once.
            bench.wait_ready(READY_S)
            assert bench.now() > t_before, 'simulated time went on'

            bench.set_speed(3.0)                   # the new treadmill starts from 0 m/s
            bench.wait_speed_settled(3.0, tol=1e-9, timeout=60)
            v2 = bench.wait_verdict(_fire(bench), timeout=READY_S)
            assert v2.shimmy and abs(v2.delay - 10.0) <= 1.5e-3, v2
            assert v2.roller_speed == 3.0 and v2.imu_lost == 0, v2
    finally:
        for p in reversed(procs):
            if p.running:
                p.stop()
    for p in procs:
        assert not tracebacks(p.output), p.output
