"""A seeded scenario fuzzer on the real bench: one truth per fact, whatever happens.

The five nodes as processes on real DDS, and a random sequence of what users do and what
goes wrong: fires, roller speeds, the simulator killed or stopped and restarted, the
detector killed or stopped and restarted, a second simulator for a while, run-time
``imu_rate_hz`` changes, a second recorder SIGKILLed (its bag recovered afterwards).
After each scenario:

- every hit a simulator applied has exactly one verdict (a hit two simulators applied:
  one for both);
- ``caster-bench analyze`` of the bag replays every recorded verdict (no disagreement);
- the loss figures of the verdicts (each hit's window), of ``metadata.yaml`` and of
  ``caster-bench info`` equal an independent count from the bag (tests.integration.
  bag_truth: the mcap and rosbags libraries), for the finished bag and the recovered one.

Wall budget: ``CASTER_BENCH_FUZZ_S`` (default 90 s: scenarios of up to
``CASTER_BENCH_FUZZ_SCENARIO_S`` = 30 s of actions are run while one of 10 s or more fits);
seed: ``CASTER_BENCH_FUZZ_SEED`` (default from the clock), printed on failure and in the
summary; ``scripts/fuzz_bench.sh`` runs it longer.
"""

from __future__ import annotations

import json
import os
import random
import signal
import time
from pathlib import Path

import yaml
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from caster_sim.ros.contract import (
    CLOCK_READER_QOS, CLOCK_TOPIC, DETECTOR_STATE_QOS, DETECTOR_STATE_TOPIC, FIRE_SERVICE,
    HIT_ACK_TOPIC, OUTCOMES, TREADMILL_NODE, VERDICT_TOPIC, decode_ack, decode_detector_state,
    decode_verdict)
from tests.bag._helpers import run_cli
from tests.integration import bag_truth
from tests.integration._harness import NodeProcess, RosHelper, wait_until
from tests.integration.test_plain_defaults import (DETECTOR, PENDULUM, RECORDER, SIM,
                                                   STARTUP_S, TREADMILL)

BUDGET_S = float(os.environ.get('CASTER_BENCH_FUZZ_S', '90'))
SCENARIO_S = float(os.environ.get('CASTER_BENCH_FUZZ_SCENARIO_S', '30'))
RTF = 3.0
SETTLE_S = 20.0          # wall s the verdicts of the last hits may take after the actions
DEAF_S = 30.0            # wall s a restarted detector may hear nothing (wait_detector)
LATCHED = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
SUMMARY = Path(os.environ.get('CASTER_BENCH_FUZZ_SUMMARY', '')) if os.environ.get(
    'CASTER_BENCH_FUZZ_SUMMARY') else None


class Scenario:
    """One random scenario on a bench of its own (see the module doc)."""

    def __init__(self, seed: int, env: dict, out: Path):
        self.rng = random.Random(seed)
        self.seed = seed
        self.env = dict(env, XDG_STATE_HOME=str(out / 'state'))   # the detector's journal
        self.out = out
        self.nodes: list[NodeProcess] = []
        self.log: list[str] = []
        self.rate = 1000
        self.deaf_restarts = 0

    # -- processes ------------------------------------------------------------------------
    def start(self, exe, **params) -> NodeProcess:
        p = NodeProcess(*exe, params=params or None, env=self.env, check_exit=False).start()
        self.nodes.append(p)
        return p

    def start_sim(self) -> NodeProcess:
        return self.start(SIM, real_time_factor=RTF, imu_rate_hz=self.rate)

    def stop(self, p: NodeProcess, kill: bool) -> None:
        if kill:
            os.killpg(p.proc.pid, signal.SIGKILL)
            p.proc.wait(10)
        else:
            p.stop()

    def say(self, what: str) -> None:
        self.log.append(f'{time.monotonic() - self.t0:6.1f} s: {what}')

    # -- the scenario ---------------------------------------------------------------------
    def run(self, ros: RosHelper, seconds: float) -> None:
        self.t0 = time.monotonic()
        self.rec = self.start(RECORDER, output_dir=str(self.out), bag_name='bag')
        self.rec_b = self.start(RECORDER, output_dir=str(self.out), bag_name='killed')
        self.sim = self.start_sim()
        self.start(TREADMILL)
        self.start(PENDULUM)
        self.det = self.start(DETECTOR)
        self.acks = ros.record(HIT_ACK_TOPIC, Float64MultiArray, qos=LATCHED, raw=False)
        self.verdicts = ros.record(VERDICT_TOPIC, Float64MultiArray, qos=LATCHED, raw=False)
        self.state = ros.record(DETECTOR_STATE_TOPIC, Float64MultiArray,
                                qos=DETECTOR_STATE_QOS, raw=False)
        self.clock = ros.record(CLOCK_TOPIC, Clock, qos=CLOCK_READER_QOS)
        ros.wait_for_service(Trigger, FIRE_SERVICE, timeout=STARTUP_S)
        self.wait_detector()
        wait_until(lambda: ros.call(Trigger, FIRE_SERVICE, timeout=10).success, STARTUP_S,
                   'a first fire applied', interval=0.5)
        self.say('bench up: a first hit applied')
        second = None
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            r = self.rng.random()
            if r < 0.45:
                res = self.ask(lambda: ros.call(Trigger, FIRE_SERVICE, timeout=5))
                self.say(f'fire: {res.message if res else res}')
            elif r < 0.55:
                speed = self.rng.choice([0.3, 1.0, 2.5])
                self.ask(lambda: ros.set_parameter(f'/{TREADMILL_NODE}', 'speed', speed, 5))
                self.say(f'speed {speed}')
            elif r < 0.63:
                kill = self.rng.random() < 0.5
                self.stop(self.sim, kill)
                self.say(f'simulator {"killed" if kill else "stopped"}')
                time.sleep(self.rng.uniform(0.0, 2.0))
                self.sim = self.start_sim()
                self.say('simulator started')
            elif r < 0.71:
                kill = self.rng.random() < 0.5
                self.stop(self.det, kill)
                self.say(f'detector {"killed" if kill else "stopped"}')
                time.sleep(self.rng.uniform(0.0, 2.0))
                since = time.monotonic()
                self.det = self.start(DETECTOR)
                self.wait_detector(two=second is not None, since=since)
                self.say('detector started')
            elif r < 0.77 and second is None:
                second = self.start_sim()
                self.say('a second simulator')
            elif r < 0.84 and second is not None:
                second.stop()
                second = None
                self.say('the second simulator stopped')
            elif r < 0.94:
                self.rate = self.rng.choice([250, 500, 1000])
                res = self.ask(lambda: ros.set_parameters('/caster_sim',
                                                          {'imu_rate_hz': self.rate}, 5))
                self.say(f'imu_rate_hz {self.rate}: {res[0].successful if res else None}')
            elif self.rec_b.running:
                self.stop(self.rec_b, kill=True)
                self.say('second recorder killed')
            time.sleep(self.rng.uniform(0.2, 1.5))
        if second is not None:
            second.stop()
        if self.rec_b.running:
            self.stop(self.rec_b, kill=True)
            self.say('second recorder killed')
        self.settle(SETTLE_S)
        for p in (self.det, self.rec):
            p.stop()
        self.say('detector and recorder stopped')
        self.settle(5.0)        # the verdicts the detector sent as it stopped, on their way

    def ask(self, call):
        """Call a service; None when it does not answer (a node just restarted, say)."""
        try:
            return call()
        except AssertionError as e:
            self.say(f'no answer: {e}')
            return None

    def wait_detector(self, two: bool = False, since: float = -1.0) -> None:
        """Wait for the detector ready; with two simulators (never ready then), up.

        ``since`` [s, monotonic]: its start. Ready is a state that arrived after it: the
        state a killed detector left (transient local) says ready until discovery drops
        it, and a hit fired then has no detector at all.

        A restarted detector that DDS delivers nothing of the simulator to (no /clock, no
        sample, for DEAF_S, while this test hears its /clock) is restarted once more, as
        docs/ros-interfaces.md tells a user, and counted (``deaf_restarts``): Fast DDS
        does that now and then to a participant started where one of the same node was
        just stopped or killed (7 of 180 restarts by hand, 2 of 31 fuzzer runs).
        """
        if two:
            self.det.wait_for_output('watching /caster/imu', timeout=STARTUP_S)
            return

        def states():
            return [decode_detector_state(m.data)
                    for t, m in self.state.items(max(self.state.count - 50, 0)) if t > since]

        def ready():
            return any(s.ready for s in states())
        if since < 0.0:
            wait_until(ready, STARTUP_S, 'the detector ready', interval=0.1)
            return
        try:
            wait_until(ready, DEAF_S, 'the restarted detector ready', interval=0.1)
            return
        except AssertionError:
            heard = states()
            deaf = heard and not any(s.simulator_alive or s.imu_received for s in heard)
            clock = [t for t, _ in self.clock.items(max(self.clock.count - 10, 0))]
            if not (deaf and self.sim.running and clock and clock[-1] > since + DEAF_S / 2):
                wait_until(ready, STARTUP_S - DEAF_S, 'the detector ready', interval=0.1)
                return
        self.say(f'the restarted detector heard nothing of the simulator in {DEAF_S:g} s '
                 '(no /clock, no sample; this test hears its /clock): restarted it')
        self.deaf_restarts += 1
        self.stop(self.det, kill=False)
        since = time.monotonic()
        self.det = self.start(DETECTOR)
        wait_until(ready, STARTUP_S, 'the detector ready after a second restart',
                   interval=0.1)

    def applied(self) -> dict:
        """Every applied hit the simulators acknowledged: {hit id: [acks]}."""
        out: dict[float, list] = {}
        for m in self.acks.messages():
            a = decode_ack(m.data)
            if a.applied and a not in out.get(a.hit_id, []):
                out.setdefault(a.hit_id, []).append(a)
        return out

    def answered(self) -> dict:
        out: dict[float, list] = {}
        for m in self.verdicts.messages():
            v = decode_verdict(m.data)
            out.setdefault(v.hit_id, []).append(v)
        return out

    def settle(self, seconds: float) -> None:
        """Wait until every applied hit has its verdict (or ``seconds`` passed)."""
        def done():
            return set(self.applied()) <= set(self.answered())
        try:
            wait_until(done, seconds, 'a verdict for every applied hit', interval=0.2)
        except AssertionError:
            pass                                # stopping the detector answers the rest

    def close(self) -> None:
        for p in self.nodes:
            if p.running:
                p.stop()


def _info(bag) -> dict:
    r = run_cli('info', str(bag), '--json')
    assert r.returncode in (0, 3), r.stdout + r.stderr
    return json.loads(r.stdout)


def _compare_losses(where: str, counted: list[dict], truth: list[dict]) -> None:
    """Every run's figures equal the independent ones (in any order of the runs)."""
    keys = ('received', 'at_start', 'in_gaps', 'at_end', 'lost', 'lost_at_least')

    def rows(xs):
        return sorted((tuple(r[k] for k in keys) for r in xs), key=repr)
    assert rows(counted) == rows(truth), f'{where}: {counted} != independent {truth}'


def check(sc: Scenario) -> dict:
    """Check the scenario's invariants; return its figures."""
    applied, answered = sc.applied(), sc.answered()
    # every applied hit: exactly one verdict
    missing = sorted(set(applied) - set(answered))
    twice = {h: [OUTCOMES.get(v.outcome) for v in vs] for h, vs in answered.items()
             if len(vs) > 1}
    assert not missing and not twice, (missing, twice, applied)
    bag, killed = sc.out / 'bag', sc.out / 'killed'
    # analyze replays every verdict
    r = run_cli('analyze', str(bag), '--json')
    assert r.returncode == 0, r.stderr[-3000:]
    rows = [json.loads(line) for line in r.stdout.splitlines()]
    disagree = [h for h in rows if h['agree'] is False]
    assert not disagree, disagree
    explained = [h for h in rows if h['detector_verdicts'] == 1 and h['agree'] is None]
    agreed = {(h['hit_id'], h['t_hit_s']) for h in rows if h['agree']}
    # the losses: metadata.yaml, info, each verdict's window, against an independent count
    writers, acks = bag_truth.read(bag)
    truth = bag_truth.losses(writers, end_clean=True)
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())
    custom = meta['rosbag2_bagfile_information']['custom_data']
    _compare_losses('metadata.yaml', json.loads(custom['caster_bench.loss'])['/caster/imu']
                    ['runs'], truth)
    _compare_losses('info', _info(bag)['imu_loss']['/caster/imu']['runs'], truth)
    windows = 0
    for hit_id, t_hit, sent in acks:         # where the detector had what the bag has
        v = answered.get(hit_id, [None])[0]
        if v is None or v.t_hit != t_hit or (hit_id, t_hit) not in agreed or \
                v.imu_lost < 0 or v.t_verdict != v.t_verdict:
            continue
        w = bag_truth.writer_of(writers, sent)
        assert w is not None, (v, sent)
        assert v.imu_lost == w.window_missing(round(t_hit * 1e9),
                                              round(v.t_verdict * 1e9)), v
        windows += 1
    # the killed recorder's bag, and the one recovered from it: "at least N, end unknown"
    if killed.exists():
        r = run_cli('recover', str(killed))
        assert r.returncode == 0, r.stdout + r.stderr
        recovered = Path(str(killed) + '.recovered')
        kw, _ = bag_truth.read(recovered)
        ktruth = bag_truth.losses(kw, end_clean=False)
        custom = yaml.safe_load((recovered / 'metadata.yaml').read_text())[
            'rosbag2_bagfile_information']['custom_data']
        if not kw:     # killed before its first Imu sample (under load it subscribes late)
            for b in (killed, recovered):
                assert '/caster/imu' not in _info(b)['imu_loss'], b
            assert '/caster/imu' not in json.loads(custom['caster_bench.loss'])
        for b in (killed, recovered) if kw else ():
            info = _info(b)
            _compare_losses(f'info {b.name}', info['imu_loss']['/caster/imu']['runs'],
                            ktruth)
            text = info['imu_loss_text']['/caster/imu']
            assert 'end unknown' in text and not text.startswith('0 lost'), text
        if kw:
            _compare_losses('recovered metadata.yaml', json.loads(
                custom['caster_bench.loss'])['/caster/imu']['runs'], ktruth)
    return {'hits': len(applied), 'verdicts': sum(map(len, answered.values())),
            'deaf_restarts': sc.deaf_restarts,
            'runs': len(writers), 'windows_checked': windows,
            'explained': len(explained),
            'outcomes': sorted({OUTCOMES.get(v.outcome) for vs in answered.values()
                                for v in vs})}


def test_random_scenarios_on_the_real_bench_keep_one_truth(ros_env, tmp_path):
    seed = int(os.environ.get('CASTER_BENCH_FUZZ_SEED', time.time_ns() % 10**6))
    deadline = time.monotonic() + BUDGET_S
    done = []
    k = 0
    overhead = 20.0          # wall s of a scenario besides its actions (measured after one)
    while True:
        actions_s = min(SCENARIO_S, deadline - time.monotonic() - overhead)
        if done and actions_s < 10.0:
            break
        sc = Scenario(seed + k, ros_env, tmp_path / f'scenario{k}')
        sc.out.mkdir()
        began = time.monotonic()
        try:
            with RosHelper(f'fuzz_{k}') as ros:
                sc.run(ros, max(actions_s, 10.0))
                figures = check(sc)
        except BaseException as e:
            print(f'\nfuzzer seed {sc.seed} (CASTER_BENCH_FUZZ_SEED={sc.seed} to run it '
                  'again):\n' + '\n'.join(sc.log))
            for i, p in enumerate(sc.nodes):
                print(f'--- {p.name} (exit {p.returncode}) ---\n{p.output[-4000:]}')
                # the whole log beside the bag (pytest --basetemp keeps it)
                (sc.out / f'{i:02d}-{p.name}.log').write_text(p.output)
            if not isinstance(e, Exception):
                raise
            # the seed and the last of what happened in the one line a CI summary keeps
            det = getattr(sc, 'det', None)
            tail = ' | '.join(det.output.strip().splitlines()[-6:]) if det else ''
            ended = ', '.join([f'{p.name} {p.proc.poll()}' for p in sc.nodes
                               if not p.running][-12:])
            raise AssertionError(f'fuzzer seed {sc.seed}: {e} [the last actions: '
                                 f"{' | '.join(sc.log[-8:])}] [exited: {ended or 'none'}] "
                                 f'[the detector: {tail}]') from e
        finally:
            sc.close()
        overhead = time.monotonic() - began - max(actions_s, 10.0)
        figures['seed'] = sc.seed
        done.append(figures)
        print(f'\nscenario seed {sc.seed}: {figures}\n' + '\n'.join(sc.log))
        k += 1
    total = {'scenarios': len(done), **{
        k: sum(f[k] for f in done)
        for k in ('hits', 'verdicts', 'windows_checked', 'explained', 'deaf_restarts')}}
    print(f'fuzzer: {total}')
    if SUMMARY is not None:
        with open(SUMMARY, 'a') as f:
            f.write(json.dumps({'total': total, 'scenarios': done}) + '\n')
