"""Per-hit analysis of a recorded bench run (a rosbag2 MCAP bag).

The hits are those the simulator applied: its acknowledgements on ``/caster_sim/hit_ack``
(``std_msgs/msg/Float64MultiArray`` ``[hit_id, status, t_applied_s, duration_s, peak_N,
t_requested_s]``, status applied or applied late; rejected hits are listed, not analysed).
A bag without that topic falls back to the announced hits on ``/pendulum/hit``
(``[t_start_s, duration_s, peak_N, ...]``), and says so. For every hit the analysis gives:
the roller speed at the hit (``/treadmill/speed``), the detector's verdict (its
``/shimmy/verdict`` record for that hit, else the first ``/shimmy/detected`` after the
hit), and, from the raw lateral acceleration samples
(``linear_acceleration.y`` of ``/caster/imu``, times from the header stamps), the
amplitude, the dominant frequency, the envelope growth or decay rate and the paper's
ten-second criterion recomputed with :func:`caster_sim.physics.shimmy.judge` -- the same code the
detector runs, so the two verdicts must agree; :attr:`HitAnalysis.agree` is False when
they do not. A hit the detector did not judge (its samples did not cover the window) is
reported as not judged, and the recomputed verdict is not judged either where the bag's
own samples do not cover the window (:func:`caster_bench.coverage.first_uncovered`, the
detector's rule): neither is ever counted as decayed or shimmy.

The Imu samples missing from the bag are counted by :mod:`caster_bench.sample_loss` (the
one count of the bench: sequence numbers, checked at the end against the last ``/clock``);
the damage the reader found in the files is in :attr:`Recording.damage`.

Times: hits, Imu stamps and verdict times are simulated seconds; messages without a stamp
(speed, Bool verdict) are placed by their receive (log) time, which the Imu stream maps to
simulated time (each Imu message has both).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from caster_sim.ros.cdr import imu_stamp_accel
from ..coverage import first_uncovered
from .. import sample_loss
from caster_sim.ros.contract import (ACK_STATUS, CLOCK_TOPIC, DETECTED_TOPIC, HIT_ACK_TOPIC,
                                     HIT_TOPIC, IMU_TOPIC, SPEED_TOPIC, VERDICT_TOPIC,
                                     decode_ack, decode_verdict, speed_problem)
from caster_sim.physics.shimmy import (DURATION_S, THRESHOLD_MPS2, WINDOW_S, amplitude,
                                       dominant_frequency, envelope_rate, judge)


@dataclass
class Hit:
    """A hit the simulator applied, as read from a bag."""

    t_start: float       # s, simulated
    duration: float      # s
    peak: float          # N, signed along +y
    log_time: int        # ns


@dataclass
class DetectorStatus:
    """One status of the detector on /diagnostics, as read from a bag."""

    log_time: int
    state: str
    t_hit: float | None
    verdict_time: float | None
    amplitude: float | None
    frequency: float | None
    roller_speed: float | None


@dataclass
class Recording:
    """The series of a bag the analysis needs."""

    imu_t: np.ndarray            # s, simulated (header stamps), sorted
    imu_a: np.ndarray            # m/s^2, lateral
    imu_log: np.ndarray          # ns, receive time
    hits: list[Hit]
    speed: list[tuple[int, float]]          # (log ns, m/s)
    verdicts: list[tuple[int, bool]]        # (log ns, shimmy)
    statuses: list[DetectorStatus]
    imu_topic: str = IMU_TOPIC
    imu_seq: np.ndarray | None = None          # publication sequence numbers, as imu_t
    imu_loss: sample_loss.Loss | None = None   # samples missing from the bag
    hit_source: str = HIT_ACK_TOPIC            # where the hits come from
    rejected: list[str] = field(default_factory=list)   # hits the simulator did not apply
    damage: list[str] = field(default_factory=list)     # what the reader found wrong

    def sim_to_log(self, t: float) -> float:
        """Convert simulated time t [s] to log time [ns] (from the Imu stamps)."""
        if self.imu_t.size < 2:
            return math.nan
        return float(np.interp(t, self.imu_t, self.imu_log.astype(float)))

    def log_to_sim(self, ns: float) -> float:
        """Convert log time [ns] to simulated time [s] (from the Imu stamps)."""
        if self.imu_t.size < 2:
            return math.nan
        return float(np.interp(ns, self.imu_log.astype(float), self.imu_t))


def acked_hit(values, log_time: int) -> tuple[Hit | None, str]:
    """Return the applied hit of one acknowledgement (``contract.decode_ack``) and its status.

    A hit that was not applied gives (None, why not).
    """
    try:
        ack = decode_ack(values)
    except ValueError:
        return None, f'malformed acknowledgement {list(values)}'
    if ack.applied and math.isfinite(ack.t_applied):
        return Hit(ack.t_applied, ack.duration, ack.peak, log_time), ACK_STATUS[ack.status]
    return None, (f'hit {ack.hit_id:.0f} requested at t={ack.t_requested:.6f} s was not '
                  f"applied (status {ack.status}: {ACK_STATUS.get(ack.status, 'unknown')})")


def load(bag_path: str, imu_topic: str = IMU_TOPIC, hit_topic: str = HIT_TOPIC,
         speed_topic: str = SPEED_TOPIC, detected_topic: str = DETECTED_TOPIC,
         verdict_topic: str = VERDICT_TOPIC) -> Recording:
    """Read the series of ``bag_path``; BagInputError (one line) when it is not a bag."""
    from rosbags.typesys import Stores, get_typestore

    from ..bag.reader import Bag, BagInputError

    from ..bag.payloads import (BOOL, CLOCK_TYPE, FLOAT64, IMU_TYPE, MULTI_ARRAY, Undecodable,
                                decodable)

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
    t_list, a_list, log_list, seq_list, ns_list = [], [], [], [], []
    announced: list[Hit] = []
    acked: list[Hit] = []
    rejected: list[str] = []
    has_ack = has_clock = False
    last_clock = None
    speed, verdicts, statuses = [], [], []
    topics = [imu_topic, hit_topic, HIT_ACK_TOPIC, CLOCK_TOPIC, speed_topic, detected_topic,
              verdict_topic]
    expected = dict(zip(topics, (IMU_TYPE, MULTI_ARRAY, MULTI_ARRAY, CLOCK_TYPE, FLOAT64, BOOL,
                                 MULTI_ARRAY)))
    for m in decodable(bag.messages(topics), expected, undecodable, ts):
        if m.topic == imu_topic:
            t, a = imu_stamp_accel(m.data)
            ns_list.append(sample_loss.stamp_ns(m.data))
            t_list.append(t)
            a_list.append(a)
            log_list.append(m.log_time)
            seq_list.append(m.sequence)
        elif m.topic == CLOCK_TOPIC:
            has_clock = True
            last_clock = sample_loss.stamp_ns(m.data)
        elif m.topic == HIT_ACK_TOPIC:
            has_ack = True
            hit, why = acked_hit(list(ts.deserialize_cdr(m.data, m.type).data), m.log_time)
            (acked.append(hit) if hit is not None else rejected.append(why))
        elif m.topic == hit_topic:
            d = list(ts.deserialize_cdr(m.data, m.type).data)
            if len(d) >= 3 and all(math.isfinite(x) for x in d[:3]):
                announced.append(Hit(float(d[0]), float(d[1]), float(d[2]), m.log_time))
        elif m.topic == speed_topic:
            v = float(ts.deserialize_cdr(m.data, m.type).data)
            if speed_problem(v) is None:     # as the nodes: a rogue value is no speed
                speed.append((m.log_time, v))
        elif m.topic == detected_topic:
            verdicts.append((m.log_time, bool(ts.deserialize_cdr(m.data, m.type).data)))
        elif m.topic == verdict_topic:
            try:
                v = decode_verdict(ts.deserialize_cdr(m.data, m.type).data)
            except ValueError:      # another layout: not the bench's verdict record
                continue
            if v.judged or v.unjudged:
                statuses.append(DetectorStatus(m.log_time, v.state, v.t_hit, v.t_verdict,
                                               v.amplitude, v.frequency, v.roller_speed))
    t = np.asarray(t_list, dtype=float)
    loss = sample_loss.count(seq_list, ns_list, last_clock, clock_known=has_clock) \
        if t.size else None
    a = np.asarray(a_list, dtype=float)
    lg = np.asarray(log_list, dtype=np.uint64)      # MCAP log times are u64
    sq = np.asarray(seq_list, dtype=np.int64)
    order = np.argsort(t, kind='stable')
    t, a, lg, sq = t[order], a[order], lg[order], sq[order]
    if t.size:
        keep = np.concatenate([[True], np.diff(t) > 0])   # drop duplicate stamps
        t, a, lg, sq = t[keep], a[keep], lg[keep], sq[keep]
    hits = acked if has_ack else announced
    hits.sort(key=lambda h: h.t_start)
    uniq: list[Hit] = []
    for h in hits:
        if not uniq or abs(h.t_start - uniq[-1].t_start) > 1e-9:
            uniq.append(h)
    speed.sort()
    verdicts.sort()
    statuses.sort(key=lambda s: s.log_time)
    return Recording(t, a, lg, uniq, speed, verdicts, statuses, imu_topic, sq, loss,
                     HIT_ACK_TOPIC if has_ack else hit_topic, rejected,
                     bag.problems() + undecodable.problems())


@dataclass
class HitAnalysis:
    """The analysis of one hit: the detector's verdict beside the recomputed one."""

    index: int
    t_hit_s: float
    pulse_duration_s: float
    pulse_peak_N: float
    roller_speed_mps: float | None
    detector_shimmy: bool | None          # None: no verdict for this hit in the bag
    detector_outcome: str | None          # shimmy, decayed, not judged: ... (None: none)
    detector_source: str | None           # "/shimmy/verdict" or "/shimmy/detected"
    detector_verdict_time_s: float | None
    recomputed_shimmy: bool | None        # None: the record ends (or a new hit) first
    recomputed_verdict_time_s: float | None
    agree: bool | None
    amplitude_mps2: float                 # criterion's amplitude at its verdict (last window)
    peak_amplitude_mps2: float            # half peak-to-peak over the whole response
    frequency_hz: float                   # dominant frequency of the response
    envelope_rate_per_s: float            # + growth, - decay
    samples: int
    imu_missing: int                      # samples missing in the response (sample_loss)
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


def _missing(rec: Recording, sel: np.ndarray) -> int:
    """Count the samples missing between the first and the last selected one."""
    t = rec.imu_t[sel]
    if t.size < 2:
        return 0
    seq = rec.imu_seq[sel] if rec.imu_seq is not None else np.zeros(t.size)
    return sample_loss.count(seq, np.rint(t * 1e9).astype(np.int64)).in_gaps


def analyze(rec: Recording, threshold: float = THRESHOLD_MPS2, duration: float = DURATION_S,
            window: float = WINDOW_S) -> list[HitAnalysis]:
    """Analyse every applied hit of ``rec`` with the criterion's parameters."""
    out = []
    t, a = rec.imu_t, rec.imu_a
    for i, hit in enumerate(rec.hits):
        t_next = rec.hits[i + 1].t_start if i + 1 < len(rec.hits) else math.inf
        notes: list[str] = []
        # the hit and the next one in receive time (for the unstamped messages)
        log_hit = rec.sim_to_log(hit.t_start) if t.size >= 2 and t[0] <= hit.t_start <= t[-1] \
            else float(hit.log_time)
        log_next = (rec.sim_to_log(t_next) if math.isfinite(t_next) and t.size >= 2
                    and t_next <= t[-1] else math.inf)
        # roller speed: the last value received before the hit (else the first after)
        before = [v for lg, v in rec.speed if lg <= log_hit]
        after = [v for lg, v in rec.speed if lg > log_hit]
        speed = before[-1] if before else (after[0] if after else None)
        if speed is None:
            notes.append('no roller speed in the bag')
        # detector's verdict
        det, src, det_t, outcome = None, None, None, None
        for st in rec.statuses:
            if st.t_hit is not None and abs(st.t_hit - hit.t_start) < 1e-6:
                src, det_t, outcome = VERDICT_TOPIC, st.verdict_time, st.state
                det = st.state == 'shimmy' if st.state in ('shimmy', 'decayed') else None
                break
        bools = [v for lg, v in rec.verdicts if log_hit < lg <= log_next]
        if outcome is None and bools:
            det, src, outcome = bools[0], DETECTED_TOPIC, 'shimmy' if bools[0] else 'decayed'
        elif det is not None and bools and bools[0] != det:
            notes.append(f'{DETECTED_TOPIC} said {bools[0]} but {VERDICT_TOPIC} said {det}')
        if outcome is None:
            notes.append('no detector verdict for this hit in the bag')
        elif det is None:
            notes.append(f'the detector did not judge this hit ({outcome})')
        # the response in the raw samples
        sel = (t >= hit.t_start - 1.0) & (t < t_next)
        ts_, as_ = t[sel], a[sel]
        verdict = judge(ts_, as_, hit.t_start, threshold, duration, window) \
            if ts_.size > 1 and ts_[-1] >= hit.t_start else None
        gap = first_uncovered(ts_, hit.t_start, float(np.median(np.diff(ts_)))) \
            if ts_.size > 1 else None
        if gap is not None and (verdict is None or ts_[gap] <= verdict.t_verdict):
            notes.append(f"not recomputed: the bag's Imu samples do not cover the hit's window "
                         f'(none from t={ts_[gap - 1] if gap else hit.t_start:.6f} s to '
                         f't={ts_[gap]:.6f} s)')
            verdict = None
        elif verdict is None:
            notes.append("the record (or the next hit) ends before the criterion's verdict")
        t_end = verdict.t_verdict if verdict is not None else (
            float(ts_[-1]) if ts_.size else hit.t_start)
        resp = (ts_ >= hit.t_start + hit.duration) & (ts_ <= t_end)
        tr, ar = ts_[resp], as_[resp]
        missing = _missing(rec, sel & (t >= hit.t_start) & (t <= t_end))
        if missing:
            notes.append(f'{missing} Imu samples missing in the response: the recomputed '
                         'verdict may be off')
        rec_shimmy = verdict.shimmy if verdict is not None else None
        agree = None if (det is None or rec_shimmy is None) else (det == rec_shimmy)
        out.append(HitAnalysis(
            index=i + 1, t_hit_s=hit.t_start, pulse_duration_s=hit.duration,
            pulse_peak_N=hit.peak, roller_speed_mps=speed, detector_shimmy=det,
            detector_outcome=outcome,
            detector_source=src, detector_verdict_time_s=det_t,
            recomputed_shimmy=rec_shimmy,
            recomputed_verdict_time_s=verdict.t_verdict if verdict is not None else None,
            agree=agree,
            amplitude_mps2=verdict.amplitude if verdict is not None else math.nan,
            peak_amplitude_mps2=amplitude(ar),
            frequency_hz=dominant_frequency(tr, ar),
            envelope_rate_per_s=envelope_rate(tr, ar),
            samples=int(tr.size), imu_missing=missing, t_end_s=t_end,
            threshold_mps2=threshold, duration_s=duration, window_s=window, notes=notes))
    return out


def response(rec: Recording, hit: HitAnalysis, before: float = 0.2):
    """(t - t_hit [s], lateral acceleration) of one hit, for plots."""
    sel = (rec.imu_t >= hit.t_hit_s - before) & (rec.imu_t <= hit.t_end_s)
    return rec.imu_t[sel] - hit.t_hit_s, rec.imu_a[sel]


def analyze_bag(bag_path: str, threshold: float = THRESHOLD_MPS2,
                duration: float = DURATION_S, window: float = WINDOW_S, **topics):
    """Read ``bag_path`` and analyse its hits; (recording, analyses)."""
    rec = load(bag_path, **topics)
    return rec, analyze(rec, threshold, duration, window)
