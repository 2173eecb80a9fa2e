"""Faults on the real bench: a simulator killed and restarted, hits the simulator rejects.

Real executables with their defaults (resolved as ``ros2 run`` does) on real DDS.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from caster_sim.ros.contract import (
    ACK_APPLIED_LATE, ACK_DURATION, ACK_HORIZON, ACK_MALFORMED, ACK_PEAK, CLOCK_TOPIC,
    DETECTOR_NODE, DETECTOR_STATE_QOS, DETECTOR_STATE_TOPIC, DIAGNOSTICS_TOPIC, FIRE_SERVICE,
    HIT_ACK_QOS, HIT_ACK_TOPIC, HIT_QOS, HIT_TOPIC, PENDULUM_NODE, RECORDER_NODE, SIM_NODE,
    SPEED_TOPIC, STATE_QOS, STATE_TOPIC, TREADMILL_NODE, VERDICT_QOS, VERDICT_TOPIC, Hit,
    decode_ack, decode_detector_state, decode_verdict, encode_hit, roller_speed)
from tests.integration._harness import NodeProcess, RosHelper, tracebacks, wait_until
from tests.integration.test_plain_defaults import (DETECTOR, PENDULUM, RECORDER, SIM,
                                                   STARTUP_S, TREADMILL, fire_until_applied, start,
                                                   verdict_for)

RTF = float(os.environ.get('CASTER_BENCH_TEST_RTF', '3.0'))
# A SIGKILLed simulator is noticed within this many wall seconds: 1 s of /clock silence
# (sim_watch.ALIVE_TIMEOUT_S) after the last /clock arrived, which can be up to about 1 s
# after it was sent: Fast DDS holds the traffic of a participant that exchanged reliable
# data with a peer that died without a goodbye until its shared-memory port fails a
# health check (healthy_check_timeout_ms, 1000). Measured from the bag of such a run: the
# detector's and the pendulum's messages of the 1.5 s after the kill arrived together,
# the detector's last samples 1 s late, its ERROR 2.1 s after the kill.
NOTICE_S = 3.0
WATCHERS = (PENDULUM_NODE, DETECTOR_NODE, TREADMILL_NODE, RECORDER_NODE)
ERROR, STALE = (int.from_bytes(x, 'little') for x in (DiagnosticStatus.ERROR,
                                                      DiagnosticStatus.STALE))


def start_sim(ros_env) -> NodeProcess:
    return NodeProcess(*SIM, params={'real_time_factor': RTF}, env=ros_env,
                       check_exit=False).start()


@contextlib.contextmanager
def running(nodes: list):
    """Stop every node in ``nodes`` (it may grow) at the end; show their output on failure."""
    try:
        yield nodes
    except BaseException:
        for p in nodes:
            p.stop()
            print(f'--- output of {p.name} (exit code {p.returncode}) ---\n{p.output}')
        raise
    finally:
        for p in nodes:
            if p.running:
                p.stop()


def record_bench(ros):
    """Record /diagnostics, the acks, the verdicts and the detector's state."""
    reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    return (ros.record(DIAGNOSTICS_TOPIC, DiagnosticArray, qos=reliable, raw=False),
            ros.record(HIT_ACK_TOPIC, Float64MultiArray, qos=HIT_ACK_QOS, raw=False),
            ros.record(VERDICT_TOPIC, Float64MultiArray, qos=VERDICT_QOS, raw=False),
            ros.record(DETECTOR_STATE_TOPIC, Float64MultiArray, qos=DETECTOR_STATE_QOS,
                       raw=False))


def statuses(diags, since: float):
    """(arrival, node name, level, message) of every status received after ``since``."""
    out = []
    for t, arr in diags.items():
        if t >= since:
            for st in arr.status:
                level = int.from_bytes(st.level, 'little') if isinstance(st.level, bytes) \
                    else int(st.level)
                out.append((t, st.name, level, st.message))
    return out


def watcher_saw_simulator(diags, name: str) -> bool:
    """Say whether ``name`` said on /diagnostics that the simulator is alive."""
    return any(st.name == name and any(kv.key == 'simulator_alive' and kv.value == 'true'
                                       for kv in st.values)
               for _, arr in diags.items() for st in arr.status)


def test_a_killed_simulator_is_noticed_and_a_restarted_one_works_again(ros_env, tmp_path):
    sim = start_sim(ros_env)
    procs = [start(ros_env, exe, tmp_path) for exe in (TREADMILL, PENDULUM, DETECTOR, RECORDER)]
    with running([sim, *procs]) as nodes, RosHelper('fault_user') as ros:
        diags, acks, verdicts, detector = record_bench(ros)
        speeds = ros.record(SPEED_TOPIC, Float64, qos=QoSProfile(
            depth=1000, reliability=ReliabilityPolicy.RELIABLE), raw=False)
        wait_until(lambda: {PENDULUM_NODE, DETECTOR_NODE} <= {
            i.node_name for i in ros.node.get_subscriptions_info_by_topic(HIT_ACK_TOPIC)},
            STARTUP_S, 'the pendulum and the detector subscribing the acks')
        r = ros.set_parameter(f'/{TREADMILL_NODE}', 'speed', 0.3)
        assert r.successful, r.reason
        verdict_for(verdicts, fire_until_applied(ros, acks), 30)
        # every watcher has heard the simulator (under load the recorder's discovery of it
        # can take longer than the hit: nothing it could then notice)
        wait_until(lambda: all(watcher_saw_simulator(diags, n) for n in WATCHERS), STARTUP_S,
                   'every watcher saying the simulator is alive')

        # SIGKILL: no goodbye, /clock just stops
        os.killpg(sim.proc.pid, signal.SIGKILL)
        t_kill = time.monotonic()
        sim.proc.wait(10)
        time.sleep(NOTICE_S - (time.monotonic() - t_kill))
        refused = ros.call(Trigger, FIRE_SERVICE)
        t_refused = time.monotonic()
        assert not refused.success and SIM_NODE in refused.message, refused.message
        assert t_refused - t_kill < NOTICE_S + 1.0, 'the refusal came too late'
        for name in WATCHERS:
            seen = [s for s in statuses(diags, t_kill) if s[1] == name
                    and s[2] in (ERROR, STALE)
                    and SIM_NODE in s[3]]
            assert seen and seen[0][0] - t_kill <= NOTICE_S, \
                (name, [s for s in statuses(diags, 0) if s[1] == name][-5:], t_kill)

        # a new simulator: the pendulum fires on its clock, the treadmill ramps from
        # the new simulator's rest (0 m/s) without a step, the detector judges
        n_speeds = speeds.count
        states = ros.record(STATE_TOPIC, JointState, qos=STATE_QOS)
        sim = start_sim(ros_env)
        nodes.append(sim)
        r = ros.set_parameter(f'/{TREADMILL_NODE}', 'speed', 2.5)
        assert r.successful, r.reason
        speeds.wait_for_last(lambda m: m.data == 2.5, timeout=60,
                             what='the roller at 2.5 m/s on the new simulator')
        # and the simulator has taken it: catching up after its start, it runs ahead of
        # the treadmill's answers to its /clock (a hit then met 2.458 m/s)
        states.wait_for_last(lambda m: roller_speed(m) == 2.5, timeout=60,
                             what="the simulator's own roller at 2.5 m/s")
        # the detector says it is fed by the new simulator (a hit before its first new
        # sample is not judged: under load its reader can match seconds late)
        detector.wait_for_last(lambda m: decode_detector_state(m.data).ready, timeout=60,
                               what=f'{DETECTOR_STATE_TOPIC} ready again')
        ack = fire_until_applied(ros, acks)
        assert ack.t_applied < 60.0, f'hit at {ack.t_applied} s: not the new clock'
        v = verdict_for(verdicts, ack, 30)
        assert v.outcome == 1 and v.roller_speed == 2.5, v
        # the treadmill's speed since the restart (what the new simulator gets): from
        # 0 (not its own 0.3 m/s), in steps of one /clock step at 2 m/s^2 (x 1.5 at
        # most); the simulator's first ticks catch up in chunks of up to 0.2 s
        ramp = np.array([m.data for m in speeds.messages(n_speeds)])
        assert ramp[0] == 0.0 and ramp[-1] == 2.5, ramp[:5]
        assert np.count_nonzero((ramp > 0.0) & (ramp < 2.5)) >= 5, ramp[:20]
        assert np.diff(ramp).max() <= 2.0 * 1.5 * 0.2 + 1e-9, ramp[:20]
    for p in procs:
        assert p.returncode == 0 and not tracebacks(p.output), p.output


def test_rejected_hits_are_acknowledged_as_such_and_never_watched(ros_env):
    sim = start_sim(ros_env)
    det = start(ros_env, DETECTOR)
    try:
        with RosHelper('ack_user') as ros:
            acks = ros.record(HIT_ACK_TOPIC, Float64MultiArray, qos=HIT_ACK_QOS, raw=False)
            verdicts = ros.record(VERDICT_TOPIC, Float64MultiArray, qos=VERDICT_QOS,
                                  raw=False)
            diags = ros.record(DIAGNOSTICS_TOPIC, DiagnosticArray, qos=QoSProfile(
                depth=1000, reliability=ReliabilityPolicy.RELIABLE), raw=False)
            wait_until(lambda: DETECTOR_NODE in {
                i.node_name for i in ros.node.get_subscriptions_info_by_topic(HIT_ACK_TOPIC)},
                STARTUP_S, 'the detector subscribing the acks')
            acks.wait_for_publishers(1, timeout=STARTUP_S)
            clock = ros.record(CLOCK_TOPIC, Clock, qos=10, raw=False)
            clock.wait_for_count(1, timeout=STARTUP_S)

            def now() -> float:
                c = clock.last().clock
                return c.sec + c.nanosec * 1e-9
            t0 = now()
            bad = [(Hit(t0 + 1.0, math.nan, 20.0, 1.0), ACK_MALFORMED),
                   (Hit(t0 + 1.0, -0.01, 20.0, 2.0), ACK_DURATION),
                   (Hit(t0 + 1.0, 0.01, math.nan, 3.0), ACK_MALFORMED),
                   (Hit(t0 + 1.0, 0.01, 1e12, 4.0), ACK_PEAK),
                   (Hit(math.nan, 0.01, 20.0, 5.0), ACK_MALFORMED),
                   (Hit(t0 + 1e6, 0.01, 20.0, 6.0), ACK_HORIZON),
                   (Hit(t0 + 1.0, 0.01, 20.0, 7.5), ACK_MALFORMED)]
            for hit, _ in bad:
                ros.publish(HIT_TOPIC, encode_hit(hit), qos=HIT_QOS)
            acks.wait_for_count(len(bad), timeout=10)
            got = [decode_ack(m.data) for m in acks.messages()]
            assert [a.status for a in got] == [s for _, s in bad], got
            assert not any(a.applied or not math.isnan(a.t_applied) for a in got), got
            assert all(a.reason.startswith(f'hit {a.hit_id:.0f} rejected') for a in got[:-1])

            # a hit in the simulated past: applied at once, and so acknowledged; fired once
            # the detector is fed (a hit before its first sample is, rightly, not judged)
            detector = ros.record(DETECTOR_STATE_TOPIC, Float64MultiArray,
                                  qos=DETECTOR_STATE_QOS, raw=False)
            detector.wait_for_last(lambda m: decode_detector_state(m.data).ready, timeout=60,
                                   what=f'{DETECTOR_STATE_TOPIC} ready')
            ros.publish(HIT_TOPIC, encode_hit(Hit(-100.0, 0.01, 20.0, 8.0)), qos=HIT_QOS)
            acks.wait_for_count(len(bad) + 1, timeout=10)
            late = decode_ack(acks.messages()[-1].data)
            assert late.status == ACK_APPLIED_LATE and late.t_requested == -100.0, late
            assert t0 < late.t_applied < now() + 1e-9, (t0, late)
            # the detector watched that one only: its verdict names hit 8, at t_applied
            v = verdict_for(verdicts, late, 30)
            assert v.t_hit == late.t_applied and v.judged, v
            assert [decode_verdict(m.data).hit_id for m in verdicts.messages()] == [8.0]
            last = [st for arr in diags.messages() for st in arr.status
                    if st.name == DETECTOR_NODE][-1]
            assert {kv.key: kv.value for kv in last.values}['hits'] == '1', last
    finally:
        for p in (det, sim):
            if p.running:
                p.stop()
    assert det.returncode == 0 and not tracebacks(det.output), det.output


def test_two_simulators_in_one_domain_are_named_and_no_hit_is_fired_until_one_stops(
        ros_env, tmp_path):
    # A second sim_node by mistake: /clock jumps between two times. The pendulum must not
    # fire on either clock, the watchers say why; once one stops, the bench works again.
    procs = [start(ros_env, exe, tmp_path) for exe in (TREADMILL, PENDULUM, DETECTOR)]
    with running([start_sim(ros_env), *procs]) as nodes, RosHelper('two_sims_user') as ros:
        diags, acks, verdicts, detector = record_bench(ros)
        ack = fire_until_applied(ros, acks)      # one simulator: the bench works
        nodes.append(start_sim(ros_env))
        t_second = time.monotonic()

        fired = [f'hit {ack.hit_id:.0f} ']     # what the pendulum said it fired

        def refusing() -> bool:
            r = ros.call(Trigger, FIRE_SERVICE)
            if r.success:                        # before it saw the second simulator
                fired.append(r.message.split('applied')[0])
            return 'two simulators' in r.message
        wait_until(refusing, STARTUP_S, 'the pendulum refusing: two simulators', interval=0.5)
        for name in (PENDULUM_NODE, DETECTOR_NODE, TREADMILL_NODE):
            wait_until(lambda: any(s[1] == name and s[2] == ERROR and 'two simulators'
                                   in s[3] for s in statuses(diags, t_second)), 10,
                       f'{name} reporting two simulators on {DIAGNOSTICS_TOPIC}')
        detector.wait_for_last(lambda m: not decode_detector_state(m.data).ready,
                               timeout=5, what=f'{DETECTOR_STATE_TOPIC} not ready')
        n_acks = acks.count
        for _ in range(3):                       # and it stays so
            r = ros.call(Trigger, FIRE_SERVICE)
            assert not r.success and 'two simulators' in r.message, r.message
            time.sleep(0.5)
        # acks that came since are those of hits fired before the refusals (the second
        # simulator's writer may match this reader late), none of a new hit
        late = [decode_ack(m.data) for m in acks.messages(n_acks)]
        assert all(any(f'hit {a.hit_id:.0f} ' == f for f in fired) for a in late), (
            late, fired)

        nodes[-1].stop()                         # one left: it works again
        ack = fire_until_applied(ros, acks, timeout=30)
        v = verdict_for(verdicts, ack, 60)
        assert v.judged, v
    for p in procs:
        assert p.returncode == 0 and not tracebacks(p.output), p.output
