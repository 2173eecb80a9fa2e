"""BenchClient's readiness and waits against a real detector on real DDS.

It reads the detector's machine state (/shimmy_detector/state), not /diagnostics text,
and a wait that runs out says what it waited for.
"""

from __future__ import annotations

import time

import pytest

from caster_bench.bench.client import BenchClient, BenchTimeout
from caster_sim.ros.contract import DETECTOR_NODE, DETECTOR_STATE_TOPIC, VERDICT_TOPIC
from tests.integration._harness import NodeProcess, wait_until, tracebacks

DETECTOR_ONLY = ((VERDICT_TOPIC, 'pub', DETECTOR_NODE),
                 (DETECTOR_STATE_TOPIC, 'pub', DETECTOR_NODE))


def test_a_detector_without_imu_is_not_ready_and_a_verdict_wait_times_out_cleanly(ros_env):
    with NodeProcess('caster_bench', 'detector_node', env=ros_env) as det, \
            BenchClient(use_sim_time=False, required_endpoints=DETECTOR_ONLY) as bench:
        # its state arrives (transient local) and says it would judge nothing: no Imu
        state = wait_until(bench.detector_state, 30, f'a state on {DETECTOR_STATE_TOPIC}')
        assert not state.ready and state.imu_received == 0, state
        missing = bench.missing()
        assert any('ready to judge' in m for m in missing), missing
        with pytest.raises(BenchTimeout, match='a verdict for the hit at t=1.000000 s'):
            bench.wait_verdict(1.0, timeout=0.3)
        # a stopped detector's last state is not ready, and an old state goes stale
        assert det.stop() == 0, det.output
        time.sleep(3.0)
        assert any('ready to judge' in m for m in bench.missing())
    assert not tracebacks(det.output), det.output
