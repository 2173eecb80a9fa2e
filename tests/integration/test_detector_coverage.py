"""/shimmy_detector never judges a window its Imu samples do not cover.

Real executable, real DDS: a hit before its first sample, a gap inside the window, an
Imu stream that stops while /clock runs. Each ends as a distinct ``not judged`` outcome
on /shimmy/verdict, no /shimmy/detected, WARN or ERROR on /diagnostics. And
/shimmy_detector/state tells programs whether a hit applied now would be judged (the
client's readiness).

The test plays the simulator with real publishers (helpers of test_pendulum_detector).
"""

from __future__ import annotations

from contextlib import contextmanager
import math
import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from std_msgs.msg import Float64MultiArray

from caster_sim.ros.contract import (
    ACK_APPLIED, DETECTOR_STATE_QOS, DETECTOR_STATE_TOPIC, HIT_ACK_QOS, HIT_ACK_TOPIC,
    OUTCOME_SHIMMY, OUTCOME_UNJUDGED_GAP, OUTCOME_UNJUDGED_SILENT, OUTCOME_UNJUDGED_START,
    OUTCOME_UNJUDGED_STOPPED, VERDICT_QOS, VERDICT_TOPIC, HitAck, decode_detector_state,
    decode_verdict, encode_ack)
from tests.integration._harness import NodeProcess, RosHelper, tracebacks
from tests.integration.test_pendulum_detector import (
    DT, detector_values, link_detector, play, publish_clock, synthetic_stream)

SUSTAINED = (0.5, 1.0)   # synthetic_stream: a decaying sine after 0.5 s, sustained after 1 s
HIT = 1.0


@contextmanager
def _detector(ros_env, state: bool = False):
    """Start the detector node and link the test to it; stop it cleanly (exit 0) at the end.

    Yields ``(node, ros, diags, detected, verdicts, states)``.
    """
    node = NodeProcess('caster_bench', 'detector_node', env=ros_env).start()
    try:
        ros, *recorders = _connect(state)
    except BaseException:
        node.stop()
        raise
    try:
        yield (node, ros, *recorders)
    finally:
        _stop(node, ros)


def _connect(state: bool):
    ros = RosHelper('test_detector_coverage').__enter__()
    verdicts = ros.record(VERDICT_TOPIC, Float64MultiArray, qos=VERDICT_QOS, raw=False)
    states = ros.record(DETECTOR_STATE_TOPIC, Float64MultiArray, qos=DETECTOR_STATE_QOS,
                        raw=False)
    diags, detected = link_detector(ros)
    ros.wait_for_publishers(VERDICT_TOPIC, timeout=30)
    if state:
        ros.wait_for_publishers(DETECTOR_STATE_TOPIC, timeout=30)
    return ros, diags, detected, verdicts, states


def _stop(node, ros):
    try:
        ros.__exit__(None, None, None)
    finally:
        if node.running:
            assert node.stop() == 0, node.output
    assert not tracebacks(node.output), node.output


def _one_verdict(verdicts, node, diags, timeout=20.0):
    msg = verdicts.wait_for(lambda m: True, timeout=timeout,
                            what=f'an outcome on {VERDICT_TOPIC}\n{node.output}')
    return decode_verdict(msg.data)


def _unjudged_status(diags):
    return diags.wait_for(lambda m: (lambda v: v is not None and v['state'] == 'unjudged')(
        detector_values(m)), timeout=10, what='a status of the unjudged hit')


def test_a_hit_before_the_detectors_first_sample_is_not_judged(ros_env):
    # The detector hears of the hit (its acknowledgement) before any Imu sample, and the
    # samples begin 0.5 s after the hit: a flat start it must not call "decayed".
    with _detector(ros_env) as (node, ros, diags, detected, verdicts, _):
        t, a, keep = synthetic_stream(2.5, SUSTAINED)
        keep &= t >= HIT + 0.5
        a[:] = 0.0                    # what a decayed caster looks like: flat
        play(ros, t, a, keep, (HIT,))
        v = _one_verdict(verdicts, node, diags)
        assert v.outcome == OUTCOME_UNJUDGED_START and v.unjudged and not v.judged, v
        assert v.t_hit == HIT and math.isnan(v.amplitude), v
        assert abs(v.t_verdict - (HIT + 0.5)) <= 1.5 * DT, v   # its first sample
        st = detector_values(_unjudged_status(diags))
        assert st['_level'] == DiagnosticStatus.WARN, st
        assert 'not judged' in st['_message'] and 'started late' in st['_message'], st
        time.sleep(0.5)
        assert detected.count == 0, [m.data for m in detected.messages()]
        assert verdicts.count == 1, [decode_verdict(m.data) for m in verdicts.messages()]


def test_a_gap_in_the_window_is_not_judged_and_two_missing_samples_are_tolerated(ros_env):
    # A sustained vibration after the hit: without the gap it is shimmy at t = 11 s. Two
    # samples missing at 1.5 s are tolerated, 50 missing at 2.0 s end the watch unjudged.
    with _detector(ros_env) as (node, ros, diags, detected, verdicts, _):
        t, a, keep = synthetic_stream(2.5, SUSTAINED)
        for t_gap, n in ((1.5, 2), (2.0, 50)):
            i = int(np.searchsorted(t, t_gap))
            keep[i:i + n] = False
        play(ros, t, a, keep, (HIT,))
        v = _one_verdict(verdicts, node, diags)
        assert v.outcome == OUTCOME_UNJUDGED_GAP and v.unjudged, v
        first_after = float(t[int(np.searchsorted(t, 2.0)) + 50])
        assert abs(v.t_verdict - first_after) <= 1e-9, v
        st = detector_values(_unjudged_status(diags))
        assert 'no /caster/imu sample between' in st['_message'], st
        assert detected.count == 0


def test_an_imu_stream_that_stops_while_the_clock_runs_is_not_judged(ros_env):
    with _detector(ros_env) as (node, ros, diags, detected, verdicts, _):
        t, a, keep = synthetic_stream(1.6, SUSTAINED)
        play(ros, t, a, keep, (HIT,))
        t0 = time.monotonic()
        sim_t = 1.6
        while verdicts.count == 0 and time.monotonic() - t0 < 10.0:
            sim_t += 0.01                       # the simulator runs on, no Imu arrives
            publish_clock(ros, sim_t)
            time.sleep(0.01)
        v = _one_verdict(verdicts, node, diags, timeout=1.0)
        waited = time.monotonic() - t0
        assert v.outcome == OUTCOME_UNJUDGED_SILENT and v.unjudged, v
        assert 2.0 <= waited <= 4.5, f'{waited:.2f} s until the silence was judged'

        def silent_error(m):
            s = detector_values(m)
            return (s is not None and s['_level'] == DiagnosticStatus.ERROR
                    and 'no /caster/imu sample of run' in s['_message'])
        diags.wait_for(silent_error, timeout=5, what='an ERROR status naming the silent Imu')
        assert detected.count == 0


def _play_until_stopped(ros, t, a, keep):
    try:
        play(ros, t, a, keep, (HIT,))
    except AssertionError:        # the detector stopped: no subscriber matched any more
        pass


def test_the_detector_state_says_when_a_hit_would_be_judged(ros_env):
    with _detector(ros_env, state=True) as (node, ros, diags, detected, verdicts, states):
        first = decode_detector_state(states.wait_for(lambda m: True, timeout=10,
                                                      what='a detector state').data)
        assert not first.ready and math.isnan(first.roller_speed), first
        # 20 simulated s at 2000 samples per wall second: still streaming when it stops
        t, a, keep = synthetic_stream(20.0, SUSTAINED)
        player = threading.Thread(target=_play_until_stopped, args=(ros, t, a, keep),
                                  daemon=True)
        player.start()
        v = _one_verdict(verdicts, node, diags)
        assert v.outcome == OUTCOME_SHIMMY, v   # a covered window is judged as before
        live = decode_detector_state(states.wait_for(
            lambda m: (lambda d: d.ready and d.verdicts == 1)(decode_detector_state(m.data)),
            timeout=5, what='a ready state after the verdict').data)
        assert live.roller_speed == 2.5 and abs(live.imu_interval - DT) < 1e-9, live
        assert live.hits == 1 and live.verdicts == 1 and live.simulator_alive, live
        n = states.count
        assert node.stop() == 0, node.output       # Ctrl-C while the stream goes on
        after = [decode_detector_state(m.data) for m in states.messages(n)]
        assert after and not after[-1].ready, after
        player.join(15.0)


def test_a_lowered_imu_rate_is_measured_and_a_window_across_it_is_not_judged(ros_env):
    # 1 kHz up to 1 s, then 10 Hz (imu_rate_hz lowered at run time): each 10 Hz sample
    # arrives alone, and the detector must still measure the new interval. The watch of
    # the hit at 0.5 s spans the change: not judged, and no sample is called lost.
    with _detector(ros_env) as (node, ros, diags, detected, verdicts, _):
        fast = np.round(np.arange(1, 1001) * DT, 9)
        slow = np.round(1.0 + np.arange(1, 81) * 0.1, 9)
        t = np.concatenate([fast, slow])
        a = 5.0 * np.sin(2 * np.pi * 3.0 * t)
        keep = np.ones(t.size, bool)
        play(ros, t[:1000], a[:1000], keep[:1000], (0.5,))
        play(ros, t[1000:], a[1000:], keep[1000:], (), rate=40.0)
        v = _one_verdict(verdicts, node, diags)
        assert v.outcome == OUTCOME_UNJUDGED_GAP and v.t_verdict == slow[0], v
        st = detector_values(_unjudged_status(diags))
        assert 'none lost by sequence numbers' in st['_message'], st
        publish_clock(ros, float(t[-1]))
        last = diags.wait_for(lambda m: (lambda s: s is not None and float(
            s['last_imu_stamp_s']) >= t[-1] - 1e-9)(detector_values(m)), timeout=10,
            what='a status after the last sample')
        values = detector_values(last)
        assert abs(float(values['imu_interval_s']) - 0.1) < 1e-9, values
        assert values['imu_lost'] == '0', values


def test_bad_inputs_are_never_judged(ros_env):
    # An "applied" acknowledgement without a finite time is not watched; ten samples with
    # a NaN acceleration inside a real hit's window are missing samples, not a vibration
    # that never falls below the threshold.
    with _detector(ros_env, state=True) as (node, ros, diags, detected, verdicts, states):
        for t_applied in (math.nan, -48.0):    # -48: it passed for a restarted simulator
            ros.publish(HIT_ACK_TOPIC, encode_ack(HitAck(7.0, ACK_APPLIED, t_applied, 0.01,
                                                         20.0, 0.5)), HIT_ACK_QOS)
            node.wait_for_output('ignored an acknowledgement of an applied hit without a '
                                 f'finite time >= 0: t_applied_s={t_applied!r}', timeout=10)
        t, a, keep = synthetic_stream(2.5, SUSTAINED)
        i = int(np.searchsorted(t, 1.8))
        a[i:i + 10] = math.nan
        # fed before the hit, as the detector says (discovery can cost the first samples)
        play(ros, t[:400], a[:400], keep[:400], ())
        states.wait_for(lambda m: decode_detector_state(m.data).ready, timeout=10,
                        what='the detector ready')
        play(ros, t[400:], a[400:], keep[400:], (HIT,))
        v = _one_verdict(verdicts, node, diags)
        assert v.outcome == OUTCOME_UNJUDGED_GAP and v.t_hit == HIT, v
        assert abs(v.t_verdict - t[i + 10]) <= 1e-9, v
        assert verdicts.count == 1 and detected.count == 0
        assert 'non-finite linear_acceleration.y dropped' in node.output, node.output


def test_the_rule_of_coverage():
    """The pure rule behind the outcomes above, at its edges."""
    from caster_bench.coverage import MAX_SPACING_SAMPLES, first_uncovered
    t = np.round(np.arange(1, 101) * DT, 9)
    assert first_uncovered(t, 0.05, DT) is None                      # begins before the hit
    assert first_uncovered(t[60:], 0.05, DT) == 0                     # begins 11 ms after it
    assert first_uncovered(t[52:], 0.05, DT) is None                  # 3 ms after: ok
    assert first_uncovered(t[53:], 0.05, DT) == 0                     # 4 ms after: not
    assert first_uncovered(t[60:], 0.05, DT, prev=0.04) == 0          # a gap across the hit
    g = np.concatenate([t[:70], t[73:]])                               # 3 missing at 71 ms
    assert first_uncovered(g, 0.05, DT) == 70
    assert first_uncovered(g, 0.08, DT) is None                        # the gap before the hit
    assert first_uncovered(np.concatenate([t[:70], t[72:]]), 0.05, DT) is None  # 2 missing
    assert MAX_SPACING_SAMPLES == 3.5


def test_a_detector_stopped_during_a_watch_says_so(ros_env):
    # Ctrl-C 0.5 simulated s into a watch: a new detector would not take the hit up, so a
    # client waiting for its verdict hears that it will not come.
    with _detector(ros_env, state=True) as (node, ros, diags, detected, verdicts, states):
        t, a, keep = synthetic_stream(1.5, SUSTAINED)
        play(ros, t, a, keep, (HIT,))
        # stopped once it had every sample (those published but not yet delivered would
        # end the watch earlier, where its samples did)
        states.wait_for_last(lambda m: abs(decode_detector_state(m.data).last_imu_stamp
                                           - t[-1]) <= 1e-9, timeout=10,
                             what='the detector at the last sample')
        assert node.stop() == 0, node.output
        v = _one_verdict(verdicts, node, diags, timeout=5)
        assert v.outcome == OUTCOME_UNJUDGED_STOPPED and v.t_hit == HIT, v
        assert abs(v.t_verdict - 1.5) <= 1e-9, v
