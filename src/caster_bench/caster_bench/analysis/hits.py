"""Per-hit analysis of a recorded bench run (a rosbag2 MCAP bag).

The hits are those the simulator applied: its acknowledgements on ``/caster_sim/hit_ack``
(``std_msgs/msg/Float64MultiArray`` ``[hit_id, status, t_applied_s, duration_s, peak_N,
t_requested_s]``, status applied or applied late; rejected hits are listed, not analysed).
A bag without that topic falls back to the announced hits on ``/pendulum/hit``
(``[t_start_s, duration_s, peak_N, ...]``), and says so.

The samples are split into simulator runs (caster_sim.ros.runs, the rule the detector
applies live: a restarted simulator is a new run, with its own clock), and every hit
belongs to the run that applied it; a row names it. Each hit is judged again by the
detector's own engine (:mod:`caster_bench.detection.replay`), fed what the detector had
(its recorded ``/shimmy/verdict`` says where its view of the run began and where the ack
came): the replayed verdict must equal the recorded one field by field (outcome, verdict
time, amplitude, frequency, roller speed, samples missing in the window).
:attr:`HitAnalysis.agree` is False only for a true disagreement; where the inputs
differ (the bag lacks samples the detector had, or the other way round) the row says so.
A bag whose detector recorded only ``/shimmy/detected`` is compared on shimmy or not.

Besides, from the run's raw lateral acceleration (``linear_acceleration.y`` of
``/caster/imu``): the peak amplitude, the dominant frequency and the envelope growth or
decay rate of the response. The Imu samples missing from the bag are counted per run by
:mod:`caster_bench.sample_loss` (the bench's one definition); the damage the reader found
in the files is in :attr:`Recording.damage`.

Times: hits, Imu stamps and verdict times are simulated seconds of their run.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from caster_sim.ros.cdr import imu_stamp_accel, state_roller_speed
from caster_sim.ros.runs import ns_array
from .. import sample_loss
from ..detection.replay import AckRecord, Replayed, Run, Streams, replay
from caster_sim.ros.contract import (ACK_STATUS, CLOCK_TOPIC, DETECTED_TOPIC, DETECTOR_NODE,
                                     DIAGNOSTICS_TOPIC, HIT_ACK_TOPIC, HIT_TOPIC, IMU_TOPIC,
                                     OUTCOMES, STATE_TOPIC, VERDICT_TOPIC, decode_ack,
                                     decode_verdict)
from caster_sim.physics.shimmy import amplitude, dominant_frequency, envelope_rate


@dataclass
class Recording:
    """The series of a bag the analysis needs."""

    streams: Streams
    runs: list[Run]                              # the Imu of each simulator run
    detected: list[tuple[int, bool]]             # (log ns, shimmy) of /shimmy/detected
    imu_topic: str = IMU_TOPIC
    imu_loss: sample_loss.StreamLoss | None = None   # samples missing from the bag
    hit_source: str = HIT_ACK_TOPIC              # where the hits come from
    rejected: list[str] = field(default_factory=list)   # hits the simulator did not apply
    damage: list[str] = field(default_factory=list)     # what the reader found wrong
    has_detector: bool = False                   # /shimmy/verdict recorded

    @property
    def samples(self) -> int:
        """Count the Imu samples in the bag."""
        return sum(r.t.size for r in self.runs)

    def run(self, index: int) -> Run | None:
        """Return run number ``index`` (None: none)."""
        return next((r for r in self.runs if r.index == index), None)


def acked_hit(values, log_time: int, pub_time: int) -> tuple[AckRecord | None, str]:
    """Return the applied hit of one acknowledgement (``contract.decode_ack``) and its status.

    A hit that was not applied gives (None, why not).
    """
    try:
        ack = decode_ack(values)
    except ValueError:
        return None, f'malformed acknowledgement {list(values)}'
    if ack.applied and math.isfinite(ack.t_applied):
        return (AckRecord(ack.hit_id, ack.t_applied, pub_time, log_time, ack.duration,
                          ack.peak), ACK_STATUS[ack.status])
    return None, (f'hit {ack.hit_id:.0f} requested at t={ack.t_requested:.6f} s was not '
                  f"applied (status {ack.status}: {ACK_STATUS.get(ack.status, 'unknown')})")


def _detector_params(values: dict) -> tuple[float, float, float] | None:
    try:
        return tuple(float(values[k]) for k in ('threshold_mps2', 'duration_s', 'window_s'))
    except (KeyError, ValueError):
        return None


def load(bag_path: str, imu_topic: str = IMU_TOPIC, hit_topic: str = HIT_TOPIC) -> Recording:
    """Read the series of ``bag_path``; BagInputError (one line) when it is not a bag."""
    from rosbags.typesys import Stores, get_typestore

    from ..bag.reader import Bag, BagInputError

    from ..bag.payloads import BOOL, CLOCK_TYPE, IMU_TYPE, MULTI_ARRAY, Undecodable, decodable

    ts = get_typestore(Stores.ROS2_JAZZY)
    bag = Bag(bag_path)
    if bag.unusable:
        raise BagInputError(f'{bag_path}: nothing readable ('
                            + '; '.join(bag.problems()[:3]) + ')')
    imu_type = getattr(bag.topics().get(imu_topic), 'type', IMU_TYPE)
    if imu_type != IMU_TYPE:
        raise BagInputError(f'{bag_path}: {imu_topic} is {imu_type or "of an unknown type"}, '
                            f'not {IMU_TYPE}: give the Imu topic with --imu-topic')
    undecodable = Undecodable()
    imu = ([], [], [], [])                  # seq, stamp ns, a, pub ns
    state = ([], [], [], [])                # seq, stamp ns, speed, pub ns
    clock = ([], [], [])
    announced: list[AckRecord] = []
    acked: list[AckRecord] = []
    rejected: list[str] = []
    verdicts, params, detected = [], [], []
    has_ack = has_clock = has_verdict = False
    topics = [imu_topic, hit_topic, HIT_ACK_TOPIC, CLOCK_TOPIC, STATE_TOPIC, DETECTED_TOPIC,
              VERDICT_TOPIC, DIAGNOSTICS_TOPIC]
    expected = dict(zip(topics, (IMU_TYPE, MULTI_ARRAY, MULTI_ARRAY, CLOCK_TYPE,
                                 'sensor_msgs/msg/JointState', BOOL, MULTI_ARRAY,
                                 'diagnostic_msgs/msg/DiagnosticArray')))
    for m in decodable(bag.messages(topics), expected, undecodable, ts):
        if m.topic == imu_topic:
            t, a = imu_stamp_accel(m.data)
            for lst, x in zip(imu, (m.sequence, sample_loss.stamp_ns(m.data), a,
                                    m.publish_time)):
                lst.append(x)
        elif m.topic == STATE_TOPIC:
            stamp, speed = state_roller_speed(m.data)
            for lst, x in zip(state, (m.sequence, stamp, speed, m.publish_time)):
                lst.append(x)
        elif m.topic == CLOCK_TOPIC:
            has_clock = True
            for lst, x in zip(clock, (m.sequence, sample_loss.stamp_ns(m.data),
                                      m.publish_time)):
                lst.append(x)
        elif m.topic == HIT_ACK_TOPIC:
            has_ack = True
            hit, why = acked_hit(list(ts.deserialize_cdr(m.data, m.type).data), m.log_time,
                                 m.publish_time)
            (acked.append(hit) if hit is not None else rejected.append(why))
        elif m.topic == hit_topic:
            d = list(ts.deserialize_cdr(m.data, m.type).data)
            if len(d) >= 3 and all(math.isfinite(x) for x in d[:3]):
                announced.append(AckRecord(d[3] if len(d) > 3 else float(len(announced)),
                                           float(d[0]), m.publish_time, m.log_time,
                                           float(d[1]), float(d[2])))
        elif m.topic == DETECTED_TOPIC:
            detected.append((m.log_time, bool(ts.deserialize_cdr(m.data, m.type).data)))
        elif m.topic == VERDICT_TOPIC:
            try:
                v = decode_verdict(ts.deserialize_cdr(m.data, m.type).data)
            except ValueError:      # another layout: not the bench's verdict record
                continue
            has_verdict = True
            verdicts.append((v, m.publish_time))
        elif m.topic == DIAGNOSTICS_TOPIC:
            for st in ts.deserialize_cdr(m.data, m.type).status:
                if st.name == DETECTOR_NODE:
                    p = _detector_params({kv.key: kv.value for kv in st.values})
                    if p is not None:
                        params.append((m.publish_time, *p))
    imu_a = [np.asarray(x, dtype=float) if i == 2 else ns_array(x) for i, x in enumerate(imu)]
    hits = acked if has_ack else announced
    seen, uniq = set(), []
    for h in hits:                          # one record per ack (a recorder may repeat it)
        if (h.hit_id, h.t_applied, h.sent_ns) not in seen:
            seen.add((h.hit_id, h.t_applied, h.sent_ns))
            uniq.append(h)
    params.sort()
    s = Streams(imu_a[0], imu_a[1], imu_a[2], imu_a[3],
                tuple(np.asarray(x) for x in state), tuple(np.asarray(x) for x in clock),
                uniq, verdicts, params)
    loss = None
    if imu_a[0].size:
        loss = sample_loss.count(imu_a[0], imu_a[1], imu_a[3],
                                 clocks=tuple(np.asarray(x) for x in clock) if has_clock
                                 else None, end_clean=bag.end_clean()[0])
    return Recording(s, [], detected, imu_topic, loss, HIT_ACK_TOPIC if has_ack else hit_topic,
                     rejected, bag.problems() + undecodable.problems(), has_verdict)


@dataclass
class HitAnalysis:
    """The analysis of one hit: the detector's verdict beside the engine's replay."""

    index: int
    run: int                              # the simulator run that applied it (0: unknown)
    hit_id: float
    t_hit_s: float
    pulse_duration_s: float
    pulse_peak_N: float
    roller_speed_mps: float | None
    detector_outcome: str | None          # shimmy, decayed, not judged: ... (None: none)
    detector_shimmy: bool | None          # None: no verdict proper for this hit in the bag
    detector_source: str | None           # "/shimmy/verdict" or "/shimmy/detected"
    detector_verdict_time_s: float | None
    detector_verdicts: int                # recorded /shimmy/verdict messages for it
    recomputed_outcome: str | None        # the engine's replay (None: no verdict by the end)
    recomputed_shimmy: bool | None
    recomputed_verdict_time_s: float | None
    agree: bool | None                    # None: nothing to compare
    differences: list[str]                # recorded vs replayed, field by field
    amplitude_mps2: float                 # criterion's amplitude at its verdict (last window)
    peak_amplitude_mps2: float            # half peak-to-peak over the whole response
    frequency_hz: float                   # dominant frequency of the response
    envelope_rate_per_s: float            # + growth, - decay
    samples: int
    imu_missing: int                      # the bag's samples missing in the window
    t_end_s: float                        # end of the analysed response
    threshold_mps2: float
    duration_s: float
    window_s: float
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        """Return the fields as a dict, non-finite numbers as None (for JSON)."""
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, float) and not math.isfinite(v):
                d[k] = None
        return d


def _f(x: float) -> float | None:
    return x if x is not None and math.isfinite(x) else None


def _row(i: int, res: Replayed, rec: Recording, params) -> HitAnalysis:
    ack, v = res.ack, res.replayed
    run = rec.run(ack.run)
    notes: list[str] = []
    threshold, duration, window = params
    det = res.recorded[0] if res.recorded else None
    det_outcome = det.state if det is not None else None
    det_shimmy = det.shimmy if det is not None and det.judged else None
    source = VERDICT_TOPIC if det is not None else None
    if len(res.recorded) > 1:
        notes.append(f'{len(res.recorded)} verdicts recorded for this hit (one expected): '
                     + ', '.join(x.state for x in res.recorded))
    if det is None and not rec.has_detector:
        bools = _detected_after(rec, ack)
        if bools is not None:
            det_shimmy, det_outcome, source = bools, 'shimmy' if bools else 'decayed', \
                DETECTED_TOPIC
    if det_outcome is None and not res.explained:
        notes.append('no detector verdict for this hit in the bag')
    elif det is not None and not det.judged:
        notes.append(f'the detector did not judge this hit ({det_outcome})')
    if res.explained:
        notes.append(res.explained)
    if v is None:
        notes.append("the record ends before the criterion's verdict")
    rep_outcome = OUTCOMES.get(v.outcome, str(v.outcome)) if v is not None else None
    rep_shimmy = v.shimmy if v is not None and v.judged else None
    agree = res.agree
    if agree is None and source == DETECTED_TOPIC and rep_shimmy is not None:
        agree = det_shimmy == rep_shimmy
    if agree is False and res.explained:
        agree = None                     # the inputs differ: nothing to disagree on
    if ack.run == 0:
        notes.append('no Imu sample of the simulator that applied it is in the bag')
    t_end = v.t_verdict if v is not None and math.isfinite(v.t_verdict) else (
        float(run.t[-1]) if run is not None and run.t.size else ack.t_applied)
    tr = ar = np.empty(0)
    missing = 0
    if run is not None:
        resp = (run.t >= ack.t_applied + ack.duration) & (run.t <= t_end)
        tr, ar = run.t[resp], run.a[resp]
        win = np.flatnonzero((run.t >= ack.t_applied) & (run.t <= t_end))
        if win.size:
            missing = sample_loss.window_missing(run.seq, run.t, max(int(win[0]) - 1, 0),
                                                 int(win[-1]))
    speed = v.roller_speed if v is not None else (det.roller_speed if det else math.nan)
    if not math.isfinite(speed):
        notes.append('no roller speed of that run in the bag')
    return HitAnalysis(
        index=i, run=ack.run, hit_id=ack.hit_id, t_hit_s=ack.t_applied,
        pulse_duration_s=ack.duration, pulse_peak_N=ack.peak, roller_speed_mps=_f(speed),
        detector_outcome=det_outcome, detector_shimmy=det_shimmy, detector_source=source,
        detector_verdict_time_s=_f(det.t_verdict) if det is not None else None,
        detector_verdicts=len(res.recorded), recomputed_outcome=rep_outcome,
        recomputed_shimmy=rep_shimmy,
        recomputed_verdict_time_s=_f(v.t_verdict) if v is not None else None,
        agree=agree, differences=list(res.diffs) if res.agree is False else [],
        amplitude_mps2=v.amplitude if v is not None else math.nan,
        peak_amplitude_mps2=amplitude(ar), frequency_hz=dominant_frequency(tr, ar),
        envelope_rate_per_s=envelope_rate(tr, ar), samples=int(tr.size),
        imu_missing=missing, t_end_s=t_end, threshold_mps2=threshold, duration_s=duration,
        window_s=window, notes=notes)


def _detected_after(rec: Recording, ack: AckRecord) -> bool | None:
    """Return the first /shimmy/detected after the hit's ack, before the next (old bags)."""
    later = [a.log_ns for a in rec.streams.acks if a.log_ns > ack.log_ns]
    end = min(later) if later else math.inf
    for lg, shimmy in rec.detected:
        if ack.log_ns < lg <= end:
            return shimmy
    return None


def analyze(rec: Recording, threshold: float | None = None, duration: float | None = None,
            window: float | None = None) -> list[HitAnalysis]:
    """Replay the detector over every applied hit of ``rec`` (parameters: its own if None)."""
    from caster_sim.physics.shimmy import DURATION_S, THRESHOLD_MPS2, WINDOW_S
    rec.runs, results = replay(rec.streams, threshold, duration, window)
    given = (threshold, duration, window)
    out = []
    for i, res in enumerate(results):
        p = tuple(g if g is not None else d for g, d in
                  zip(given, (THRESHOLD_MPS2, DURATION_S, WINDOW_S)))
        if not any(g is not None for g in given):
            for pub, *values in rec.streams.params:
                if pub <= res.ack.sent_ns + 10 * 1e9:
                    p = tuple(values)
        out.append(_row(i + 1, res, rec, p))
    return out


def response(rec: Recording, hit: HitAnalysis, before: float = 0.2):
    """(t - t_hit [s], lateral acceleration) of one hit on its run, for plots."""
    run = rec.run(hit.run)
    if run is None:
        return np.empty(0), np.empty(0)
    sel = (run.t >= hit.t_hit_s - before) & (run.t <= hit.t_end_s)
    return run.t[sel] - hit.t_hit_s, run.a[sel]


def analyze_bag(bag_path: str, threshold: float | None = None,
                duration: float | None = None, window: float | None = None, **topics):
    """Read ``bag_path`` and analyse its hits; (recording, analyses)."""
    rec = load(bag_path, **topics)
    return rec, analyze(rec, threshold, duration, window)
