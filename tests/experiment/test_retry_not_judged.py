"""The occurrence experiment's trial fires again when the detector could not judge a hit.

On the real bench (the node executables on DDS, started as `caster-bench run` starts
them), with a real fault: right after a hit's acknowledgement on /caster_sim/hit_ack the
simulator's ``imu_rate_hz`` is lowered from 1000 to 10 Hz, so the next Imu sample comes
0.1 s later, far beyond the detector's 1 ms interval, and it ends the watch "not judged:
Imu samples missing in the window" (outcome 5 on /shimmy/verdict). Case 1 at 0.5 m/s
decays 0.79 simulated seconds after a hit (the physics core), so the lowered rate must
come within that: the real-time factor of 0.5 leaves twice that in wall time.
"""

from __future__ import annotations

import threading
import time

import pytest

from caster_bench.bench.client import BenchClient, HitNotJudged
from caster_bench.bench.definition import RECORDER, bench_nodes
from caster_bench.bench.processes import Bench, config_dir
from caster_bench.experiment.occurrence_speed import bench_trial
from caster_sim.ros.contract import OUTCOME_UNJUDGED_GAP, PENDULUM_NODE, SIM_NODE

CASE, SPEED = 1, 0.5       # m/s, case 1: decays well below its occurrence speed (~0.71)
RTF = 0.5                  # slower than real time: the fault thread has 1.4 wall s to act
RATE_HZ, LOW_HZ = 1000, 10
READY_S = 180.0            # a first start after a fresh build compiles the numba code
NOT_JUDGED = 'not judged: Imu samples missing in the window'


@pytest.fixture(scope='module')
def bench(tmp_path_factory):
    """Start the bench of case 1 (no recorder), its nodes' output in a temporary directory."""
    nodes = bench_nodes(CASE, RTF, config_dir=config_dir(), without=(RECORDER,))
    with Bench(nodes, log_dir=tmp_path_factory.mktemp('retry_bench')) as b:
        yield b


@pytest.fixture
def client(bench):
    with BenchClient() as c:
        c.wait_ready(READY_S)
        # also makes the parameter client here, not in the fault thread
        assert c.get_parameters(SIM_NODE, 'imu_rate_hz') == {'imu_rate_hz': RATE_HZ}
        # the simulator refuses an Imu rate below its state rate: lowered ahead, so the
        # fault is one quick call
        c.set_parameters(SIM_NODE, state_rate_hz=LOW_HZ)
        try:
            yield c
        finally:
            c.set_parameters(SIM_NODE, imu_rate_hz=RATE_HZ)
            c.set_parameters(SIM_NODE, state_rate_hz=100)
            c.set_parameters(PENDULUM_NODE, rearm_time=3.0)


def node_logs(bench: Bench) -> str:
    return '\n'.join(f'--- {r.name}:\n{r.log_tail(15)}' for r in bench.running)


def applied(client: BenchClient, start: int) -> list:
    return [a for a in client.acks[start:] if a.applied]


class RateFault:
    """In a thread: 10 Hz Imu right after the next applied hit.

    With ``restore``: 1000 Hz again once the detector's outcome for that hit came.
    """

    def __init__(self, client: BenchClient, restore: bool):
        self.client, self.restore = client, restore
        self.start = len(client.acks)
        self.ack = None            # the hit the rate was lowered after
        self.outcome = None        # the detector's outcome for it (if restore)
        self.error: BaseException | None = None
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _poll(self, find):
        while not self._done.is_set():
            found = find()
            if found is not None:
                return found
            time.sleep(0.002)
        raise TimeoutError('the fault thread was stopped while waiting')

    def _run(self):
        try:
            self.ack = self._poll(lambda: next(iter(applied(self.client, self.start)), None))
            self.client.set_parameters(SIM_NODE, imu_rate_hz=LOW_HZ)
            if self.restore:
                self.outcome = self._poll(lambda: next(
                    (v for v in self.client.outcomes if v.hit_id == self.ack.hit_id), None))
                self.client.set_parameters(SIM_NODE, imu_rate_hz=RATE_HZ)
        except BaseException as exc:
            self.error = exc

    def stop(self):
        self._done.set()
        self._thread.join(timeout=15.0)


def test_a_hit_not_judged_is_fired_again_and_the_second_hit_judged(bench, client):
    lines: list[str] = []
    fault = RateFault(client, restore=True)
    try:
        trial = bench_trial(client, verdict_timeout=60.0, log=lines.append)(SPEED)
    finally:
        fault.stop()
    assert fault.error is None, f'{fault.error!r}\n{node_logs(bench)}'
    first = fault.ack
    # the fault did what it should: the first hit ended not judged for the missing samples
    assert fault.outcome.outcome == OUTCOME_UNJUDGED_GAP, (fault.outcome, node_logs(bench))
    assert fault.outcome.state == NOT_JUDGED
    # one repetition, and the log says why
    repeated = [s for s in lines if 'the trial is repeated' in s]
    assert len(repeated) == 1, lines
    assert repeated[0].startswith(f'  {SPEED:.3f} m/s: the hit at t={first.t_applied:.6f} s '
                                  'was not judged by /shimmy_detector: ' + NOT_JUDGED), lines
    # the trial is the second hit's, later than the first one
    hits = applied(client, fault.start)
    assert len(hits) == 2, hits
    assert hits[0].hit_id == first.hit_id
    assert trial.t_hit_s == hits[1].t_applied and trial.t_hit_s > first.t_applied, (
        trial, hits)
    # and its verdict is the detector's real one: decayed, at this speed
    (verdict,) = [v for v in client.outcomes if v.hit_id == hits[1].hit_id]
    assert verdict.state == 'decayed' and verdict.roller_speed == SPEED, verdict
    assert (trial.speed_mps, trial.shimmy, trial.verdict_time_s) == (
        SPEED, False, verdict.t_verdict), trial
    assert 0.2 <= verdict.delay < 2.0, verdict
    bench.check()


def test_the_error_reaches_the_caller_when_no_attempt_is_judged(bench, client):
    # The detector re-measures its interval over the last 51 stamps: the 10 Hz stream would
    # become its interval 2.5 s after the change (and be judged); the hits come faster.
    client.set_parameters(PENDULUM_NODE, rearm_time=0.5)
    lines: list[str] = []
    fault = RateFault(client, restore=False)
    try:
        with pytest.raises(HitNotJudged) as err:
            bench_trial(client, verdict_timeout=60.0, attempts=2, log=lines.append)(SPEED)
    finally:
        fault.stop()
    assert fault.error is None, f'{fault.error!r}\n{node_logs(bench)}'
    hits = applied(client, fault.start)
    assert len(hits) == 2, (hits, lines)
    assert err.value.verdict.hit_id == hits[1].hit_id, (err.value.verdict, hits)
    outcomes = [v for h in hits for v in client.outcomes if v.hit_id == h.hit_id]
    assert [v.outcome for v in outcomes] == [OUTCOME_UNJUDGED_GAP] * 2, (
        outcomes, node_logs(bench))
    assert [s for s in lines if 'the trial is repeated' in s] == [
        f'  {SPEED:.3f} m/s: {HitNotJudged(outcomes[0])}; the trial is repeated'], lines
    bench.check()
