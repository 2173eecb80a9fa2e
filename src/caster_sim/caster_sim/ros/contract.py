"""The contract between the bench's nodes: names, QoS, frames and every machine message.

Every node of caster_sim and caster_bench, the client (caster_bench.bench.client), the
bench definition, the launch file and the tests take their names from here; README.md,
"ROS interfaces", documents the same. Custom .msg packages do not build from the PyPI
wheels, so the machine messages are ``std_msgs/Float64MultiArray`` with a fixed layout
(``layout.dim[0].label`` names the fields, ``size`` = ``stride`` = their number). Each
layout has one encoder and one decoder here, over the fields of its dataclass (in the
layout's order); no program reads data out of human text.

Machine messages (all times simulated seconds, forces N):

* ``/pendulum/hit`` :class:`Hit` ``[t_start_s, duration_s, peak_N, hit_id]``: a half-sine
  lateral force pulse at A. ``hit_id`` is a whole number (as a double, exact below 2**53)
  unique per pendulum process: ``source * 2**20 + counter``, ``source`` random.
* ``/caster_sim/hit_ack`` :class:`HitAck` ``[hit_id, status, t_applied_s, duration_s,
  peak_N, t_requested_s]``: the simulator's answer to every hit it receives; ``status`` one
  of :data:`ACK_STATUS`; ``t_applied_s`` is nan for a rejected hit. :func:`ack_reason`
  gives the text of a status from the numbers (limits from PULSE_SPECS).
* ``/pendulum/state`` :class:`PendulumState` ``[armed, t_ready_s, hits, last_hit_id,
  last_t_hit_s, simulator_alive, sim_time_s, hit_subscribers]`` (armed, simulator_alive:
  0 or 1; hit_subscribers: subscriptions matched by the pendulum's /pendulum/hit writer).
* ``/shimmy/verdict`` :class:`Verdict` ``[hit_id, t_hit_s, t_verdict_s, outcome,
  amplitude_mps2, frequency_hz, roller_speed_mps, imu_lost]``; ``outcome`` 0 decayed,
  1 shimmy, 2 superseded (a later hit restarted the watch: no verdict), 3 abandoned (the
  simulator restarted before the verdict), 4 to 7 not judged: the detector's Imu samples
  do not cover the window, or it was stopped first (:data:`UNJUDGED_OUTCOMES`).
* ``/shimmy_detector/state`` :class:`DetectorState` ``[ready, roller_speed_mps,
  imu_interval_s, last_imu_stamp_s, imu_received, imu_lost, hits, verdicts,
  simulator_alive]``: what the detector hears (``ready`` 1 while a hit applied now would
  be judged: Imu samples coming, their interval known, the window fits).
* ``/caster/state`` (``sensor_msgs/JointState``): names :data:`STATE_NAMES`, roller speed in
  ``velocity[ROLLER_SPEED_INDEX]`` (:func:`roller_speed`), the swivel torque applied by the
  actuator about A [N m] in ``effort[TORQUE_EFFORT_INDEX]`` (the theta joint's effort).
* ``/caster/swivel_torque`` (``geometry_msgs/WrenchStamped``): the swivel torque command
  [N m] in ``wrench.torque.z`` (about the swivel axis A, +z up, REP-103), ``header.frame_id``
  :data:`SWIVEL_FRAME`, ``header.stamp`` the stamp of the Imu sample it answers (simulated
  time). A standard stamped type: a recorder, ``ros2 topic echo`` and any controller
  written for real hardware read it without a custom message, and the stamp is what the
  lockstep loop and the loop latency measurement need (std_msgs/Float64 has none). Only
  torque.z is used: the actuator drives the swivel axis alone.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
import functools
import math
from typing import Sequence, get_type_hints

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from caster_sim.physics.inputs import PULSE_SPECS
from caster_sim.physics.params import SPEED_MAX_MPS, value_text

# --- node names ------------------------------------------------------------------------------
SIM_NODE = 'caster_sim'
TREADMILL_NODE = 'treadmill'
PENDULUM_NODE = 'pendulum'
DETECTOR_NODE = 'shimmy_detector'
RECORDER_NODE = 'mcap_recorder'
RIG_NODE = 'swivel_rig'

# --- topics and services ------------------------------------------------------------------
CLOCK_TOPIC = '/clock'
DIAGNOSTICS_TOPIC = '/diagnostics'
IMU_TOPIC = '/caster/imu'
STATE_TOPIC = '/caster/state'
SPEED_TOPIC = '/treadmill/speed'
HIT_TOPIC = '/pendulum/hit'
HIT_ACK_TOPIC = f'/{SIM_NODE}/hit_ack'
PENDULUM_STATE_TOPIC = '/pendulum/state'
DETECTED_TOPIC = '/shimmy/detected'
VERDICT_TOPIC = '/shimmy/verdict'
DETECTOR_STATE_TOPIC = f'/{DETECTOR_NODE}/state'
FIRE_SERVICE = '/pendulum/fire'
RESET_SERVICE = f'/{SIM_NODE}/reset'
SWIVEL_TORQUE_TOPIC = '/caster/swivel_torque'
# the swivel pendulum rig (swivel_rig_node): its accelerometer, its geometry as JSON
# (std_msgs/String, transient local), the release (std_srvs/Trigger)
RIG_IMU_TOPIC = f'/{RIG_NODE}/imu'
RIG_GEOMETRY_TOPIC = f'/{RIG_NODE}/geometry'
RIG_RELEASE_SERVICE = f'/{RIG_NODE}/release'

# --- frames and fixed layouts ----------------------------------------------------------------
SWIVEL_FRAME = 'swivel_link'          # rotates with the caster (REP-103 axes)
STATE_NAMES = ('theta', 'y_A', 'beta', 'x_A')
ROLLER_SPEED_INDEX = 3                # /caster/state velocity[3]: roller speed [m/s]
TORQUE_EFFORT_INDEX = 0               # /caster/state effort[0]: applied swivel torque [N m]


def _qos(depth: int, reliable: bool = True, latched: bool = False) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


# --- QoS ---------------------------------------------------------------------------------------
# 10 s of samples at 1 kHz, kept for late joiners as rosbag2 records it: a recorder started
# after the simulator still gets the samples from the first one (Fast DDS delivered at
# most 5000 of them to a late reader in tests/integration/imu_qos_memory.py: 5 s at 1 kHz).
# A volatile writer drops what every reader acknowledged; this one keeps its history,
# about 7 MiB, one history for all readers.
IMU_QOS = _qos(10000, latched=True)
# Readers that judge the live stream (the detector) start from what comes next.
IMU_LIVE_QOS = _qos(10000)
# As deep as the Imu history: a simulator catching up publishes up to 10 s of owed samples
# in a burst (the states among them), and state_rate_hz <= imu_rate_hz, so this history
# spans at least the Imu one (depth 10 lost 569 states in such bursts). The readers (the
# treadmill, the client) take the same depth so they keep up with the burst too.
STATE_QOS = _qos(10000)
SPEED_QOS = _qos(10)
SPEED_READER_QOS = _qos(10, reliable=False)   # matches any publisher; the latest counts
# Every hit is answered: none dropped by a queue (keep-last 10 lost the oldest of a burst of
# 13 hits without an acknowledgement).
HIT_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
HIT_ACK_QOS = _qos(100, latched=True)         # a late recorder still gets the acks
RIG_GEOMETRY_QOS = _qos(1, latched=True)
PENDULUM_STATE_QOS = _qos(1, latched=True)
VERDICT_QOS = _qos(100, latched=True)         # depth 100: no verdict overwritten unsent
DETECTED_QOS = _qos(1, latched=True)
DETECTOR_STATE_QOS = _qos(1, latched=True)    # a late client gets the current state
DIAGNOSTICS_QOS = _qos(100)
CLOCK_QOS = _qos(10)
SWIVEL_TORQUE_QOS = _qos(100)                 # a command per Imu sample; none dropped
CLOCK_READER_QOS = _qos(1, reliable=False)    # as rclpy's TimeSource subscribes
# The bench's services (fire, reset, release): every request is kept until the node takes
# it, so a burst of calls all get their answer (rclpy's default, keep-last 10, dropped the
# requests beyond ten unanswered: 14 of 200 answered).
SERVICE_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)


# --- helpers ---------------------------------------------------------------------------------
def _array(label: str, values: Sequence[float]) -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=len(values), stride=len(values))]
    msg.data = [float(v) for v in values]
    return msg


def _values(data, n: int, what: str) -> list[float]:
    values = [float(x) for x in data]
    if len(values) != n:
        raise ValueError(f'{what}: expected {n} values, got {len(values)}')
    return values


# How a double of a layout becomes its dataclass field, by the field's type.
_FROM_DOUBLE = {bool: lambda x: x != 0.0, int: int, float: float}


@functools.cache
def _converters(cls) -> tuple:
    hints = get_type_hints(cls)
    return tuple(_FROM_DOUBLE[hints[f.name]] for f in fields(cls))


def _encode(obj, labels: Sequence[str]) -> Float64MultiArray:
    """Return the message of a layout dataclass: its fields in order, labelled ``labels``."""
    return _array(','.join(labels), [getattr(obj, f.name) for f in fields(obj)])


def _decode(cls, data, labels: Sequence[str], what: str):
    """Return the ``cls`` of a message's ``data`` (ValueError unless ``len(labels)`` values)."""
    values = _values(data, len(labels), what)
    return cls(*(convert(x) for convert, x in zip(_converters(cls), values)))


def speed_problem(v) -> str | None:
    """Why a ``/treadmill/speed`` value is not a roller speed (every reader ignores it).

    None for a speed in [0, SPEED_MAX_MPS] m/s; else the warning its readers log
    (throttled): a rogue NaN, -inf or 16 m/s is never taken for the roller's.
    """
    try:
        x = float(v)
    except (TypeError, ValueError):
        x = math.nan
    if math.isfinite(x) and 0.0 <= x <= SPEED_MAX_MPS:
        return None
    return (f'ignored roller speed {v!r} m/s on {SPEED_TOPIC}: allowed [0, '
            f'{SPEED_MAX_MPS:g}] m/s')


def roller_speed(state_msg) -> float:
    """Return the roller speed [m/s] of a /caster/state JointState (nan if it has none)."""
    v = state_msg.velocity
    return float(v[ROLLER_SPEED_INDEX]) if len(v) > ROLLER_SPEED_INDEX else math.nan


# --- /pendulum/hit -------------------------------------------------------------------------
HIT_FIELDS = ('t_start_s', 'duration_s', 'peak_N', 'hit_id')
HIT_ID_COUNTER_BITS = 20


def hit_id(source: int, counter: int) -> float:
    """Return the id of the ``counter``-th hit of a pendulum process with id ``source``."""
    return float((int(source) << HIT_ID_COUNTER_BITS) + (int(counter) % 2**HIT_ID_COUNTER_BITS))


@dataclass(frozen=True)
class Hit:
    """A pendulum hit as announced: half-sine of ``peak`` [N] for ``duration`` [s]."""

    t_start: float
    duration: float
    peak: float
    hit_id: float


def encode_hit(hit: Hit) -> Float64MultiArray:
    """Encode a Hit as its /pendulum/hit message."""
    return _encode(hit, HIT_FIELDS)


def decode_hit(data) -> Hit:
    """Decode the Hit of a message's ``data`` (ValueError if it does not have 4 values)."""
    return _decode(Hit, data, HIT_FIELDS, HIT_TOPIC)


# --- /caster_sim/hit_ack -------------------------------------------------------------------
ACK_FIELDS = ('hit_id', 'status', 't_applied_s', 'duration_s', 'peak_N', 't_requested_s')
ACK_APPLIED = 0             # applied at t_start as requested
ACK_APPLIED_LATE = 1        # t_start already past: applied at the current simulated time
ACK_MALFORMED = 2           # not 4 finite numbers with a whole-number hit_id
ACK_DURATION = 3            # duration outside PULSE_SPECS['duration']
ACK_PEAK = 4                # peak outside PULSE_SPECS['peak']
ACK_HORIZON = 5             # t_start more than HIT_HORIZON_S after the simulated time
#                             (or beyond PULSE_SPECS['t_start'])
ACK_NOT_RUNNING = 6         # the simulator has diverged (waits for /caster_sim/reset)
ACK_STATUS = {ACK_APPLIED: 'applied', ACK_APPLIED_LATE: 'applied late',
              ACK_MALFORMED: 'malformed', ACK_DURATION: 'duration out of range',
              ACK_PEAK: 'peak out of range', ACK_HORIZON: 'too far ahead',
              ACK_NOT_RUNNING: 'simulator not running'}
HIT_HORIZON_S = 3600.0      # a hit this far beyond the simulated time is refused


@dataclass(frozen=True)
class HitAck:
    """The simulator's answer to one hit (``t_applied`` nan when rejected)."""

    hit_id: float
    status: int
    t_applied: float
    duration: float
    peak: float
    t_requested: float

    @property
    def applied(self) -> bool:
        """Whether the simulator took the hit, on time or late."""
        return self.status in (ACK_APPLIED, ACK_APPLIED_LATE)

    @property
    def reason(self) -> str:
        """The text of the status, from the numbers (:func:`ack_reason`)."""
        return ack_reason(self)


def encode_ack(ack: HitAck) -> Float64MultiArray:
    """Encode a HitAck as its /caster_sim/hit_ack message."""
    return _encode(ack, ACK_FIELDS)


def decode_ack(data) -> HitAck:
    """Decode the HitAck of a message's ``data`` (ValueError if the count is wrong)."""
    return _decode(HitAck, data, ACK_FIELDS, HIT_ACK_TOPIC)


def _spec_text(name: str) -> str:
    return PULSE_SPECS[name].range_text()


def judge_hit(data, t_now: float, running: bool) -> HitAck:
    """Return the simulator's answer to a received hit ``data`` at simulated time ``t_now``.

    Malformed comes first, then a simulator that is not running, then the ranges of
    PULSE_SPECS, the horizon, and a start in the past (applied late, at ``t_now``).
    """
    values = [float(x) for x in data] if len(data) == len(HIT_FIELDS) else None
    if values is None:
        padded = [float(x) for x in list(data)[:4]] + [math.nan] * 4
        return HitAck(padded[3], ACK_MALFORMED, math.nan, padded[1], padded[2], padded[0])
    t_start, duration, peak, hid = values

    def ack(status: int, t_applied: float = math.nan) -> HitAck:
        return HitAck(hid, status, t_applied, duration, peak, t_start)
    if not all(math.isfinite(x) for x in values) or hid != math.floor(hid) or hid < 0:
        return ack(ACK_MALFORMED)
    if not running:
        return ack(ACK_NOT_RUNNING)
    for name, x, status in (('duration', duration, ACK_DURATION), ('peak', peak, ACK_PEAK)):
        try:
            PULSE_SPECS[name].check(name, x)
        except ValueError:
            return ack(status)
    if t_start > min(t_now + HIT_HORIZON_S, PULSE_SPECS['t_start'].high):
        return ack(ACK_HORIZON)
    if t_start < t_now:
        return ack(ACK_APPLIED_LATE, t_now)
    return ack(ACK_APPLIED, t_start)


def ack_reason(ack: HitAck) -> str:
    """One line for a HitAck, made from its numbers (what the pendulum replies)."""
    whole = math.isfinite(ack.hit_id) and ack.hit_id == math.floor(ack.hit_id)
    hid = f'{ack.hit_id:.0f}' if whole else repr(ack.hit_id)
    s = ack.status
    if s == ACK_APPLIED:
        return f'hit {hid} applied at t={ack.t_applied:.6f} s (simulated time)'
    if s == ACK_APPLIED_LATE:
        return (f'hit {hid} applied late at t={ack.t_applied:.6f} s: its t_start='
                f'{ack.t_requested:.6f} s had passed')
    head = f'hit {hid} rejected: '
    if s == ACK_MALFORMED:
        return head + ('malformed: [t_start_s, duration_s, peak_N, hit_id] must be 4 finite '
                       f'numbers, hit_id a whole number >= 0 (got t_start={ack.t_requested!r}, '
                       f'duration={ack.duration!r}, peak={ack.peak!r}, hit_id={ack.hit_id!r})')
    if s == ACK_NOT_RUNNING:
        return head + 'the simulator has diverged and waits for /caster_sim/reset'
    if s == ACK_DURATION:
        return head + f'duration={value_text(ack.duration)} s is outside {_spec_text("duration")}'
    if s == ACK_PEAK:
        return head + f'peak={value_text(ack.peak)} N is outside {_spec_text("peak")}'
    if s == ACK_HORIZON:
        return head + (f't_start={value_text(ack.t_requested)} s is more than {HIT_HORIZON_S:g} s '
                       'ahead of the simulated time')
    return head + f'unknown status {s}'


# --- /pendulum/state -------------------------------------------------------------------------
PENDULUM_STATE_FIELDS = ('armed', 't_ready_s', 'hits', 'last_hit_id', 'last_t_hit_s',
                         'simulator_alive', 'sim_time_s', 'hit_subscribers')


@dataclass(frozen=True)
class PendulumState:
    """The pendulum's state as it sees itself.

    Armed, when it re-arms, its last applied hit, and how many subscriptions its
    /pendulum/hit writer has matched (a hit published before a reader is matched is lost for
    that reader).
    """

    armed: bool
    t_ready: float
    hits: int
    last_hit_id: float
    last_t_hit: float
    simulator_alive: bool
    sim_time: float
    hit_subscribers: int


def encode_pendulum_state(s: PendulumState) -> Float64MultiArray:
    """Encode a PendulumState as its /pendulum/state message."""
    return _encode(s, PENDULUM_STATE_FIELDS)


def decode_pendulum_state(data) -> PendulumState:
    """Decode the PendulumState of a message's ``data`` (ValueError if the count is wrong)."""
    return _decode(PendulumState, data, PENDULUM_STATE_FIELDS, PENDULUM_STATE_TOPIC)


# --- /shimmy/verdict -----------------------------------------------------------------------
VERDICT_FIELDS = ('hit_id', 't_hit_s', 't_verdict_s', 'outcome', 'amplitude_mps2',
                  'frequency_hz', 'roller_speed_mps', 'imu_lost')
OUTCOME_DECAYED = 0
OUTCOME_SHIMMY = 1
OUTCOME_SUPERSEDED = 2      # a later hit restarted the watch: this hit gets no verdict
OUTCOME_ABANDONED = 3       # the simulator restarted before the verdict
# Not judged: the detector's Imu samples do not cover the window from the hit to the
# verdict, so any verdict would be made of samples it does not have.
OUTCOME_UNJUDGED_START = 4  # its first sample after the hit comes too late (it started late)
OUTCOME_UNJUDGED_GAP = 5    # samples missing in the window (gap, or a new simulator)
OUTCOME_UNJUDGED_SILENT = 6  # no Imu sample came while the simulator's clock ran on
OUTCOME_UNJUDGED_STOPPED = 7  # the detector was stopped (Ctrl-C) before the verdict
UNJUDGED_OUTCOMES = (OUTCOME_UNJUDGED_START, OUTCOME_UNJUDGED_GAP, OUTCOME_UNJUDGED_SILENT,
                     OUTCOME_UNJUDGED_STOPPED)
OUTCOMES = {OUTCOME_DECAYED: 'decayed', OUTCOME_SHIMMY: 'shimmy',
            OUTCOME_SUPERSEDED: 'superseded', OUTCOME_ABANDONED: 'abandoned',
            OUTCOME_UNJUDGED_START: 'not judged: no Imu samples at the hit',
            OUTCOME_UNJUDGED_GAP: 'not judged: Imu samples missing in the window',
            OUTCOME_UNJUDGED_SILENT: 'not judged: the Imu stream stopped',
            OUTCOME_UNJUDGED_STOPPED: 'not judged: the detector was stopped'}


@dataclass(frozen=True)
class Verdict:
    """The detector's result for one applied hit (times simulated seconds).

    shimmy: the vibration continued for the whole duration (outcome 1); amplitude
    [m/s^2] and frequency [Hz] over the last window before the verdict; roller_speed
    [m/s] at the verdict; imu_lost: Imu samples the detector missed so far.
    """

    hit_id: float
    t_hit: float
    t_verdict: float
    outcome: int
    amplitude: float
    frequency: float
    roller_speed: float
    imu_lost: int

    @property
    def shimmy(self) -> bool:
        """Whether the detector judged the hit a shimmy."""
        return self.outcome == OUTCOME_SHIMMY

    @property
    def judged(self) -> bool:
        """A verdict proper (shimmy or decayed), not a superseded or abandoned watch."""
        return self.outcome in (OUTCOME_SHIMMY, OUTCOME_DECAYED)

    @property
    def unjudged(self) -> bool:
        """The detector did not judge the hit: its Imu samples do not cover the window."""
        return self.outcome in UNJUDGED_OUTCOMES

    @property
    def state(self) -> str:
        """The outcome's name (OUTCOMES), or ``outcome N`` for an unknown number."""
        return OUTCOMES.get(self.outcome, f'outcome {self.outcome}')

    @property
    def delay(self) -> float:
        """Simulated seconds from the hit to the verdict."""
        return self.t_verdict - self.t_hit

    def describe(self) -> str:
        """Return one line for a person: the hit, the outcome and its figures."""
        if self.unjudged:
            return (f'hit at t={self.t_hit:.3f} s: NOT JUDGED ({self.state}, found at '
                    f't={self.t_verdict:.3f} s; {self.imu_lost} Imu samples lost)')
        if not self.judged:
            return f'hit at t={self.t_hit:.3f} s: no verdict ({self.state})'
        return (f'hit at t={self.t_hit:.3f} s: {"SHIMMY" if self.shimmy else "no shimmy"} '
                f'({self.state} at t={self.t_verdict:.3f} s, {self.delay:.3f} s after the hit; '
                f'amplitude {self.amplitude:.3g} m/s^2, frequency {self.frequency:.3g} Hz, '
                f'roller {self.roller_speed:.3g} m/s, {self.imu_lost} Imu samples lost)')


def encode_verdict(v: Verdict) -> Float64MultiArray:
    """Encode a Verdict as its /shimmy/verdict message."""
    return _encode(v, VERDICT_FIELDS)


def decode_verdict(data) -> Verdict:
    """Decode the Verdict of a message's ``data`` (ValueError if the count is wrong)."""
    return _decode(Verdict, data, VERDICT_FIELDS, VERDICT_TOPIC)


# --- /shimmy_detector/state --------------------------------------------------------------
DETECTOR_STATE_FIELDS = ('ready', 'roller_speed_mps', 'imu_interval_s', 'last_imu_stamp_s',
                         'imu_received', 'imu_lost', 'hits', 'verdicts', 'simulator_alive')


@dataclass(frozen=True)
class DetectorState:
    """What the detector hears, as /shimmy_detector/state carries it.

    ``ready`` while a hit applied now would be judged (Imu samples arriving, their interval
    [s] known, the window fits), the roller speed [m/s] it would report (nan before any), the
    stamp of its last Imu sample (simulated s), its counts, and whether it sees the
    simulator's /clock.
    """

    ready: bool
    roller_speed: float
    imu_interval: float
    last_imu_stamp: float
    imu_received: int
    imu_lost: int
    hits: int
    verdicts: int
    simulator_alive: bool


def encode_detector_state(s: DetectorState) -> Float64MultiArray:
    """Encode a DetectorState as its /shimmy_detector/state message."""
    return _encode(s, DETECTOR_STATE_FIELDS)


def decode_detector_state(data) -> DetectorState:
    """Decode the DetectorState of a message's ``data`` (ValueError if the count is wrong)."""
    return _decode(DetectorState, data, DETECTOR_STATE_FIELDS, DETECTOR_STATE_TOPIC)
