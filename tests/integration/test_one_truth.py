"""One truth per fact on the real bench: what the detector said live is what the bag says.

Real executables on real DDS, the cases of the issue "one truth per fact":

- a recording in which the simulator was killed and restarted twice (three runs):
  ``caster-bench analyze`` judges each hit on its own run and agrees with every verdict,
  also on the recovered bag of a recorder killed in the middle; each verdict counts the
  samples missing in its own window, not the detector's count from earlier runs;
- the killed recorder's bag and the one recovered from it say "end unknown", never
  "0 lost", and their counts are those of an independent reading of the bag;
- a hit two simulators applied, and the first hit after one of them stopped, each get
  exactly one verdict;
- a detector killed in the middle of a watch: its successor gives the hit its one
  verdict (not judged, killed), and ``caster-bench fire --wait-verdict`` hears it.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from caster_sim.ros.contract import (
    CLOCK_TOPIC, DETECTOR_NODE, DETECTOR_STATE_QOS, DETECTOR_STATE_TOPIC, DIAGNOSTICS_TOPIC,
    FIRE_SERVICE, HIT_ACK_TOPIC, HIT_QOS, HIT_TOPIC, IMU_TOPIC, OUTCOME_UNJUDGED_KILLED,
    OUTCOME_UNJUDGED_TWO_SIMS, STATE_TOPIC, VERDICT_TOPIC, Hit, decode_ack,
    decode_detector_state, decode_verdict, encode_hit, roller_speed)
from tests.bag._helpers import run_cli
from tests.integration import bag_truth
from tests.integration._harness import NodeProcess, RosHelper, wait_until
from tests.integration.test_plain_defaults import (DETECTOR, PENDULUM, RECORDER, SIM,
                                                   STARTUP_S, TREADMILL, fire_until_applied,
                                                   verdict_for)

RTF = 3.0
LATCHED = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Bench:
    """The nodes of one test, in an environment of its own (its detector's journal).

    A context: leaving it stops every node, and shows their output if the block failed.
    """

    def __init__(self, ros_env, tmp_path):
        self.env = dict(ros_env, XDG_STATE_HOME=str(tmp_path / 'state'))
        self.out = tmp_path
        self.nodes: list[NodeProcess] = []

    def __enter__(self) -> 'Bench':
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(exc_type is not None)

    def start(self, exe, **params) -> NodeProcess:
        p = NodeProcess(*exe, params=params or None, env=self.env, check_exit=False).start()
        self.nodes.append(p)
        return p

    def sim(self, subscribers: int = 0) -> NodeProcess:
        """Start a simulator, held until ``subscribers`` readers have its Imu.

        As the bench does: no sample is published before they are there.
        """
        return self.start(SIM, real_time_factor=RTF, wait_for_subscribers=subscribers)

    def recorder(self, name: str) -> NodeProcess:
        return self.start(RECORDER, output_dir=str(self.out), bag_name=name)

    def close(self, failed: bool) -> None:
        for p in reversed(self.nodes):       # the recorders last: they record to the end
            if p.running:
                p.stop()
            if failed:
                print(f'--- {p.name} (exit {p.returncode}) ---\n{p.output[-3000:]}')


def kill(p: NodeProcess) -> None:
    os.killpg(p.proc.pid, signal.SIGKILL)
    p.proc.wait(10)


def records(ros):
    acks = ros.record(HIT_ACK_TOPIC, Float64MultiArray, qos=LATCHED, raw=False)
    verdicts = ros.record(VERDICT_TOPIC, Float64MultiArray, qos=LATCHED, raw=False)
    state = ros.record(DETECTOR_STATE_TOPIC, Float64MultiArray, qos=DETECTOR_STATE_QOS,
                       raw=False)
    return acks, verdicts, state


def ready(state) -> None:
    state.wait_for_last(lambda m: decode_detector_state(m.data).ready, timeout=STARTUP_S,
                        what='the detector fed by the simulator')


@pytest.fixture(scope='module')
def three_runs(tmp_path_factory):
    """Record the simulator killed and restarted twice, one hit in each run.

    The detector starts after the first run began (it misses its first samples, as when
    the nodes are started by hand); a second recorder is killed in the second run.
    Returns the paths, the verdicts and the detector's count of run 1's lost samples.
    """
    tmp = tmp_path_factory.mktemp('three_runs')
    with Bench(dict(os.environ), tmp) as b:
        rec_a = b.recorder('full')
        rec_b = b.recorder('killed')
        b.start(TREADMILL, speed=0.3)
        b.start(PENDULUM)
        sim = b.sim(subscribers=2)             # the two recorders
        with RosHelper('three_runs') as ros:
            acks, verdicts, state = records(ros)
            speeds = ros.record(STATE_TOPIC, JointState, qos=100)
            diags = ros.record(DIAGNOSTICS_TOPIC, DiagnosticArray, qos=QoSProfile(
                depth=1000, reliability=ReliabilityPolicy.RELIABLE), raw=False)
            ros.wait_for_service(Trigger, FIRE_SERVICE, timeout=STARTUP_S)
            for rec in (rec_a, rec_b):            # both record the simulator's topics
                for topic in (IMU_TOPIC, CLOCK_TOPIC, STATE_TOPIC):
                    rec.wait_for_output(f'recording {topic} ', timeout=STARTUP_S)
            got, lost_run1 = [], None
            for run in (1, 2, 3):
                n_s = speeds.count
                if run > 1:
                    kill(sim)
                    if run == 3:
                        kill(rec_b)
                    sim = b.sim(subscribers=3 if run == 2 else 2)
                # the new run rolls at 0.3 m/s, and the detector is fed by it
                wait_until(lambda: any(roller_speed(m) == 0.3 for m in speeds.messages(n_s)),
                           STARTUP_S, f'run {run} rolling at 0.3 m/s', interval=0.2)
                if run == 1:
                    b.start(DETECTOR)             # late: run 1's first samples are not its
                    for rec in (rec_a, rec_b):
                        rec.wait_for_output(f'recording {VERDICT_TOPIC} ', timeout=STARTUP_S)
                diags.wait_for(lambda m: any(
                    s.name == DETECTOR_NODE and {kv.key: kv.value for kv in s.values}.get(
                        'run') == str(run) for s in m.status), timeout=STARTUP_S,
                    what=f'the detector fed by run {run}')
                ready(state)
                # the speed the detector would give a hit now is the new run's: a state of
                # the killed run arriving after the kill can pass the wait above (a hit then
                # met the new simulator at 0 m/s)
                state.wait_for_last(
                    lambda m: decode_detector_state(m.data).roller_speed == 0.3,
                    timeout=STARTUP_S, what=f'the detector at 0.3 m/s on run {run}')
                if run == 1:
                    lost_run1 = decode_detector_state(state.last().data).imu_lost
                ack = fire_until_applied(ros, acks)
                got.append(verdict_for(verdicts, ack, 60))
                if run == 2:
                    time.sleep(0.5)       # run 2 goes on a little in the killed recorder
        print(f'--- the full recorder ---\n{rec_a.output}')
        return {'full': tmp / 'full', 'killed': tmp / 'killed', 'verdicts': got,
                'lost_run1': lost_run1}


def _analyze(bag) -> list[dict]:
    r = run_cli('analyze', str(bag), '--json')
    assert r.returncode == 0, r.stdout + r.stderr
    return [json.loads(line) for line in r.stdout.splitlines()]


def _agree(h: dict) -> bool:
    """Say whether the row agrees, or says why the bag's inputs are not the detector's.

    A recorder starved of CPU on a loaded machine loses samples (and counts them).
    """
    return h['agree'] is True or (h['agree'] is None and any(
        'misses samples' in n or 'bag ends' in n or 'bag holds no' in n for n in h['notes']))


def test_analyze_judges_each_hit_on_its_own_run_and_agrees(three_runs):
    rows = _analyze(three_runs['full'])
    assert [h['run'] for h in rows] == [1, 2, 3] and all(map(_agree, rows)), rows
    for h, v in zip(rows, three_runs['verdicts']):
        assert h['t_hit_s'] == v.t_hit and h['detector_outcome'] == v.state, h
        if h['agree']:
            assert h['recomputed_outcome'] == v.state and h['roller_speed_mps'] == 0.3, h
    r = run_cli('recover', str(three_runs['killed']))
    assert r.returncode == 0, r.stdout + r.stderr
    rows = _analyze(str(three_runs['killed']) + '.recovered')
    assert [h['run'] for h in rows][:2] == [1, 2] and all(map(_agree, rows[:2])), rows


def test_each_verdict_counts_the_samples_missing_in_its_own_window(three_runs):
    # the detector missed the first samples of run 1 (it started late: its run total says
    # so), and maybe of runs 2 and 3: never in a verdict whose window it had whole
    writers, hits = bag_truth.read(three_runs['full'])
    assert len(writers) == 3
    checked = 0
    for v in three_runs['verdicts']:
        sent = next(p for hid, t, p in hits if hid == v.hit_id and t == v.t_hit)
        w = bag_truth.writer_of(writers, sent)
        if w.stamp[-1] < v.t_verdict * 1e9:
            continue                       # the bag lacks the window (a starved recorder)
        assert v.imu_lost == w.window_missing(round(v.t_hit * 1e9),
                                              round(v.t_verdict * 1e9)), v
        checked += 1
    assert checked >= 2, f'{checked} windows in the bag: {three_runs["verdicts"]}'
    assert three_runs['lost_run1'] > 0, three_runs['lost_run1']
    assert all(v.imu_lost == 0 for v in three_runs['verdicts']), three_runs['verdicts']


def test_a_killed_recorders_bag_says_end_unknown_as_its_recovered_copy(three_runs):
    killed = three_runs['killed']
    recovered = str(killed) + '.recovered'
    if not os.path.isdir(recovered):
        assert run_cli('recover', str(killed)).returncode == 0
    writers, _ = bag_truth.read(recovered)
    truth = bag_truth.losses(writers, end_clean=False)
    assert truth[-1]['at_end'] is None and len(truth) == 2
    for bag in (killed, recovered):
        r = run_cli('info', str(bag), '--json')
        info = json.loads(r.stdout)
        text = info['imu_loss_text']['/caster/imu']
        assert 'end unknown' in text and not text.startswith('0 lost'), text
        runs = info['imu_loss']['/caster/imu']['runs']
        assert [{k: x[k] for k in truth[0]} for x in runs] == truth, (bag, runs, truth)
        plain = run_cli('info', str(bag)).stdout
        head = next(line for line in plain.splitlines() if line.startswith('Imu in the bag'))
        assert head.split(': ', 2)[2].startswith(('at least ', 'no sample missing seen')), head
        assert ', end unknown in 2 simulator runs: run 1: ' in head, head
        for said in plain.splitlines():      # what the recorder or the recovery counted
            if said.startswith(('Recorder said', 'Recovery counted')):
                assert said.split(': ', 2)[2].startswith(
                    ('at least ', 'no sample missing seen')), said


def test_a_hit_two_simulators_applied_and_the_first_after_get_one_verdict_each(
        ros_env, tmp_path):
    with Bench(ros_env, tmp_path) as b, RosHelper('two_sims') as ros:
        b.sim()
        b.start(PENDULUM)
        b.start(DETECTOR)
        acks, verdicts, state = records(ros)
        ready(state)
        second = b.sim()
        wait_until(lambda: 'two simulators' in ros.call(Trigger, FIRE_SERVICE).message,
                   STARTUP_S, 'the pendulum refusing: two simulators', interval=0.5)
        # the detector sees them too (its /clock, by the pendulum's rule)
        state.wait_for_last(lambda m: not decode_detector_state(m.data).simulator_alive,
                            timeout=STARTUP_S, what='the detector seeing two simulators')
        # a hit by hand: both simulators apply it
        clock = decode_detector_state(state.last().data).last_imu_stamp
        # (volatile: once both simulators have matched this writer)
        ros.publish(HIT_TOPIC, encode_hit(Hit(clock + 1.0, 0.01, 20.0, 77.0)), HIT_QOS,
                    matched=2)
        wait_until(lambda: sum(decode_ack(m.data).hit_id == 77.0 for m in acks.messages())
                   >= 2, 20, 'both simulators acknowledging hit 77')
        v = verdict_for(verdicts, decode_ack(acks.messages()[-1].data), 30)
        assert v.outcome == OUTCOME_UNJUDGED_TWO_SIMS, v
        second.stop()
        ack = fire_until_applied(ros, acks, timeout=30)    # as soon as it fires again
        v2 = verdict_for(verdicts, ack, 60)
        assert v2.judged, v2
        ids = [decode_verdict(m.data).hit_id for m in verdicts.messages()]
        assert ids.count(77.0) == 1 and ids.count(ack.hit_id) == 1, ids


def test_a_detector_killed_during_a_watch_leaves_its_successor_the_verdict(
        ros_env, tmp_path):
    with Bench(ros_env, tmp_path) as b, RosHelper('killed_detector') as ros:
        b.sim()
        b.start(TREADMILL, speed=2.5)             # shimmy: a watch of ten simulated seconds
        b.start(PENDULUM)
        det = b.start(DETECTOR)
        acks, verdicts, state = records(ros)
        speeds = ros.record(STATE_TOPIC, JointState, qos=100)
        speeds.wait_for_last(lambda m: roller_speed(m) == 2.5, timeout=STARTUP_S,
                             what='the roller at 2.5 m/s')
        ready(state)
        fire = subprocess.Popen(
            [sys.executable, '-m', 'caster_bench.cli.main', 'fire', '--wait-verdict',
             '--verdict-timeout', '60'], env=b.env, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True)
        line = fire.stdout.readline()
        assert 'applied' in line, line + fire.communicate(timeout=60)[0]
        # once it watches the hit (its ack may reach the detector after the pendulum's)
        state.wait_for_last(lambda m: decode_detector_state(m.data).hits >= 1, timeout=10,
                            what='the detector watching the hit')
        kill(det)                               # mid-watch: no goodbye
        b.start(DETECTOR)
        out, _ = fire.communicate(timeout=90)
        assert fire.returncode == 1, line + out
        assert 'not judged: the detector watching it was killed' in out, out
        hit = [decode_ack(m.data) for m in acks.messages()][-1]

        def mine():
            return [v for v in map(lambda m: decode_verdict(m.data), verdicts.messages())
                    if v.hit_id == hit.hit_id]
        # the new detector's verdicts: all of them once its writer matched (latched)
        wait_until(mine, 30, f"the new detector's verdict on {VERDICT_TOPIC}")
        assert [v.outcome for v in mine()] == [OUTCOME_UNJUDGED_KILLED], mine()
