"""Node ``/caster_sim`` (``ros2 run caster_sim sim_node``): the caster model on ROS 2.

A thin adapter over :class:`caster_sim.physics.simulate.Simulator` (all physics lives in
:mod:`caster_sim.physics`); README.md, "ROS interfaces", is the contract:

* paces the simulation against the wall clock at ``real_time_factor``: a steady timer
  advances it by ``real_time_factor`` x the elapsed wall time, in whole samples (the rest
  is carried over), and publishes every sample as one ``sensor_msgs/Imu`` on
  ``/caster/imu`` (stamp = simulated time; reliable, transient local, the last 10 s kept
  for late joiners). No sample is ever skipped: a node that falls behind publishes the
  owed samples in the next chunks and reports its lag on ``/diagnostics``;
* ``/caster/state`` (``sensor_msgs/JointState``) carries the true state at
  ``state_rate_hz``;
* the latest ``/treadmill/speed`` is fed to the next chunk (linear ramp from the speed at
  the end of the previous chunk); ``/pendulum/hit`` ``[t_start_s, duration_s, peak_N,
  hit_id]`` becomes a :class:`HalfSinePulse` that the Simulator applies at its exact time
  and shape; every hit is answered on ``/caster_sim/hit_ack`` (applied, applied late, or
  rejected with a status code: caster_sim.ros.contract);
* ``/clock`` is published on every tick of the wall-clock timer, also while the start
  holds for subscribers or the integration has diverged: silence means no simulator;
* every parameter is declared with a descriptor and validated (``ros_params``); accepted
  changes take effect at once;
* a diverged state is never published: integration stops, ``/diagnostics`` says why, and
  ``/caster_sim/reset`` (``std_srvs/Trigger``) starts again from straight running.

Imu conventions (REP-145): ``linear_acceleration`` [m/s^2] is the acceleration of the
swivel axis A in the caster frame plus +g on z, ``angular_velocity`` [rad/s] has the yaw
rate on z, orientation is not measured (``orientation_covariance[0] = -1``). The other two
covariances are diagonal ``accel_noise_std**2`` / ``gyro_noise_std**2``; with the default
std 0 (exact simulation, no noise added) they are all zero, which REP-145 / Imu.msg read
as "covariance unknown".

Messages are built cheaply (3,000 Imu/s at real_time_factor 3 on two cores): a template
of each message (frame, names, covariances) is serialized once by rclpy, the byte offsets
of the fields that change (stamp, vectors) are located with sentinel values and checked
against rclpy's serialization (:class:`CdrTemplate`), and each chunk is written as one
numpy array of messages that is published row by row as serialized bytes.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any, Mapping

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from caster_sim.physics.inputs import HalfSinePulse
from caster_sim.physics.params import (GRAVITY_MPS2, SPECS, SPEED_MAX_MPS, TABLE_II,
                                       CasterParams, ParameterError)
from caster_sim.physics.simulate import SimulationDiverged, Simulator, Trajectory
from caster_sim.ros.ros_params import (Decl, ValidatedParameters, int_descriptor,
                                       spec_descriptor)
from caster_sim.ros.contract import (
    ACK_APPLIED_LATE, DIAGNOSTICS_QOS, DIAGNOSTICS_TOPIC, HIT_ACK_QOS,
    HIT_ACK_TOPIC, HIT_QOS, HIT_TOPIC, IMU_QOS, IMU_TOPIC, RESET_SERVICE, SIM_NODE, SPEED_QOS,
    SPEED_TOPIC, STATE_NAMES, STATE_QOS, STATE_TOPIC, SWIVEL_FRAME, encode_ack, judge_hit)
from caster_sim.ros.pacing import (TICK_S, ClockPublisher, SensorNoise, StartHold,
                                   chunk_samples, pacing_declarations, stamps)
from caster_sim.ros.spin import run_node

NODE_NAME = SIM_NODE

DIAG_PERIOD_S = 1.0    # wall time between routine /diagnostics
LAG_WARN_S = 0.1       # wall-clock lag behind the pacing that counts as falling behind
LATE_HIT_WARN_S = 5.0  # wall time /diagnostics stays WARN after a late hit
FINISH_ACK_TIMEOUT_S = 2.0   # wall time the exit waits for readers to acknowledge

PHYSICAL = tuple(SPECS)
PRESET_NAMES = ('eccentric_length', 'r_a', 'I_C')
_TRAJ_FIELDS = [f.name for f in dataclasses.fields(Trajectory)]


# --- messages as CDR bytes ----------------------------------------------------------------

class CdrTemplate:
    """Serialized messages of one type whose layout is fixed, built a chunk at a time.

    ``msg`` is a template (strings, sequence lengths and constant fields as they will be
    published). ``fields`` maps a name to ``(dtype, count, setter)``: ``setter(msg,
    values)`` writes ``count`` numbers into the message (e.g. a stamp, a Vector3, a
    4-element position). The byte offset of every field in rclpy's serialization is found
    by writing unique sentinel values; a second set of values written at those offsets
    must deserialize to the message rclpy would send with them (compared field by field,
    not byte by byte: CDR alignment padding is not initialised), so a layout that cannot be
    patched this way is refused at startup instead of publishing garbage.
    """

    def __init__(self, msg, fields: Mapping[str, tuple[str, int, Any]]):
        self._fields = dict(fields)
        marks = {name: self._sentinels(k, dtype, count)
                 for k, (name, (dtype, count, _)) in enumerate(self._fields.items())}
        for name, (_, _, setter) in self._fields.items():
            setter(msg, marks[name].tolist())
        template = serialize_message(msg)
        offsets = []
        for name, values in marks.items():
            pattern = values.tobytes()
            at = template.find(pattern)
            if at < 0 or template.find(pattern, at + 1) >= 0:
                raise RuntimeError(f'cannot locate field {name} in a serialized '
                                   f'{type(msg).__name__}')
            offsets.append(at)
        self.dtype = np.dtype({'names': list(self._fields),
                               'formats': [(dt, (n,)) for dt, n, _ in self._fields.values()],
                               'offsets': offsets, 'itemsize': len(template)})
        self._template = np.frombuffer(template, dtype=np.uint8)
        # check: patched bytes == rclpy's own serialization, for other values
        check = {name: self._sentinels(k + 17, dt, n)
                 for k, (name, (dt, n, _)) in enumerate(self._fields.items())}
        for name, (_, _, setter) in self._fields.items():
            setter(msg, check[name].tolist())
        patched = self.encode(1, **{k: v[None, :] for k, v in check.items()})[0].tobytes()
        if not _same_message(deserialize_message(patched, type(msg)), msg):
            raise RuntimeError(f'patching a serialized {type(msg).__name__} does not '
                               'reproduce rclpy serialization')

    @staticmethod
    def _sentinels(k: int, dtype: str, count: int) -> np.ndarray:
        base = 0x1F3A5C00 + 0x100 * k
        if np.dtype(dtype).kind == 'f':
            return np.array([(base + i) * 1.0e-3 + 0.123456789 for i in range(count)], dtype)
        return np.array([base + i for i in range(count)], dtype)

    def encode(self, n: int, **values) -> np.ndarray:
        """``(n, size)`` uint8 rows, one serialized message per row; ``values[name]`` has
        shape ``(n, count)`` (or broadcasts to it)."""
        raw = np.empty((n, self.dtype.itemsize), dtype=np.uint8)
        raw[:] = self._template
        rec = raw.view(self.dtype).reshape(n)
        for name, v in values.items():
            rec[name] = v
        return raw


def _same_message(a, b) -> bool:
    """Field-by-field equality of two messages (arrays compared element-wise)."""
    for name in a.get_fields_and_field_types():
        x, y = getattr(a, name), getattr(b, name)
        if hasattr(x, 'get_fields_and_field_types'):
            if not _same_message(x, y):
                return False
        elif isinstance(x, (str, bool, int, float)):
            if x != y:
                return False
        elif list(x) != list(y):
            return False
    return True


def _set_stamp(msg, v) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(v[0]), int(v[1])


def _set_vector(attr: str):
    def setter(msg, v) -> None:
        vec = getattr(msg, attr)
        vec.x, vec.y, vec.z = v
    return setter


def _set_seq(attr: str):
    return lambda msg, v: setattr(msg, attr, [float(x) for x in v])


def imu_template(accel_var: float = 0.0, gyro_var: float = 0.0,
                 frame_id: str = SWIVEL_FRAME) -> CdrTemplate:
    """Imu rows: fields ``stamp`` (sec, nanosec), ``acc`` and ``gyro`` (x, y, z)."""
    msg = Imu()
    msg.header.frame_id = frame_id
    msg.orientation_covariance[0] = -1.0          # REP-145: orientation not measured
    msg.angular_velocity_covariance = _diag(gyro_var)
    msg.linear_acceleration_covariance = _diag(accel_var)
    return CdrTemplate(msg, {'stamp': ('<u4', 2, _set_stamp),
                             'acc': ('<f8', 3, _set_vector('linear_acceleration')),
                             'gyro': ('<f8', 3, _set_vector('angular_velocity'))})


def state_template() -> CdrTemplate:
    """JointState rows: ``stamp``, ``position``, ``velocity``, ``effort`` (4 each)."""
    msg = JointState()
    msg.header.frame_id = SWIVEL_FRAME
    msg.name = list(STATE_NAMES)
    n = len(STATE_NAMES)
    return CdrTemplate(msg, {'stamp': ('<u4', 2, _set_stamp),
                             'position': ('<f8', n, _set_seq('position')),
                             'velocity': ('<f8', n, _set_seq('velocity')),
                             'effort': ('<f8', n, _set_seq('effort'))})


def _diag(var: float) -> np.ndarray:
    c = np.zeros(9)
    c[[0, 4, 8]] = var
    return c


# --- parameters ----------------------------------------------------------------------------

def _case_check(name: str, value: Any) -> None:
    CasterParams.from_case(value)   # ParameterError: 'case=8 is not a Table II case; ...'


def _spec_check(spec):
    return lambda name, value: spec.check(name, value)


def _preset(name: str):
    """Default of a Table II quantity: the value of the case declared before it."""
    index = {'eccentric_length': 0, 'r_a': 1, 'I_C': 2}[name]
    return lambda declared: TABLE_II[int(declared.get('case', 1))][index]


def _declarations() -> list[Decl]:
    defaults = CasterParams().as_dict()   # Table I / Table III (physics.params)
    decls = [Decl('case', 1, int_descriptor(
        'Table II preset (eccentric_length, r_a, I_C at 150 mm fork height); explicitly '
        'given values of those three win at startup; a change applies the preset',
        '1', 1, len(TABLE_II)), _case_check)]
    for name in PHYSICAL:
        spec = SPECS[name]
        default = _preset(name) if name in PRESET_NAMES else defaults[name]
        decls.append(Decl(name, default, spec_descriptor(spec), _spec_check(spec)))
    decls += [
        Decl('imu_rate_hz', 1000, int_descriptor(
            'samples per simulated second on /caster/imu (one Imu per sample)',
            'Hz', 10, 10000)),
        Decl('state_rate_hz', 100, int_descriptor(
            'messages per simulated second on /caster/state (<= imu_rate_hz)', 'Hz', 1,
            10000)),
        Decl('wait_for_subscribers', 0, int_descriptor(
            'hold the simulation at its start until /caster/imu has this many subscribers '
            '(the bench sets it so that its detector and recorder miss no sample)',
            '1', 0, 100)),
    ]
    return decls + pacing_declarations()


def caster_params_from(values: Mapping[str, Any]) -> CasterParams:
    """The CasterParams of a set of parameter values (raises ParameterError)."""
    phys = {name: float(values[name]) for name in PHYSICAL}
    case = int(values.get('case', 1))
    preset = TABLE_II.get(case)
    same = preset is not None and (phys['eccentric_length'], phys['r_a'], phys['I_C']) == preset
    return CasterParams(**phys, case=case if same else None)


def _validate(candidate: Mapping[str, Any], changed: Mapping[str, Any]) -> None:
    caster_params_from(candidate)
    if candidate['state_rate_hz'] > candidate['imu_rate_hz']:
        raise ParameterError(
            f"state_rate_hz={candidate['state_rate_hz']} Hz must not exceed "
            f"imu_rate_hz={candidate['imu_rate_hz']} Hz")


def _expand_case(given: Mapping[str, Any], current: Mapping[str, Any]) -> dict:
    """A change of ``case`` also sets that preset's eccentric_length, r_a and I_C."""
    case = given.get('case')
    if isinstance(case, int) and not isinstance(case, bool) and case in TABLE_II:
        return dict(zip(PRESET_NAMES, TABLE_II[case]))
    return {}


# --- the node ------------------------------------------------------------------------------

class CasterSimNode(Node):
    """``/caster_sim``: paces the Simulator and publishes its samples (module docstring)."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self._params = ValidatedParameters(self, _declarations(), validate=_validate,
                                           on_change=self._on_params, expand=_expand_case)
        self._params.validate_all()
        v = self._params.values
        self._rtf = float(v['real_time_factor'])
        self._publish_clock = bool(v['publish_clock'])
        self._sim = Simulator(caster_params_from(v), dt_out=1.0 / v['imu_rate_hz'])
        self._sim.advance(0, 0.0)                  # load/compile the JIT code before pacing
        self._rate = int(v['imu_rate_hz'])
        self._state_period = 1.0 / v['state_rate_hz']
        self._noise = SensorNoise(v)
        self._set_noise(v)

        self._speed_target = 0.0                   # latest /treadmill/speed
        self._speed_now = 0.0                      # speed at the end of the last chunk
        self._t_pub = self._sim.t                  # time of the last published sample
        self._failure: str | None = None
        self._late_hits = 0
        self._hits = 0
        self._published = 0
        self._lag_s = 0.0
        self._max_lag_s = 0.0
        self._behind = False
        self._last_event = ''
        self._late_hit_wall = -math.inf

        self._rejected_hits = 0
        self._imu_pub = self.create_publisher(Imu, IMU_TOPIC, IMU_QOS)
        self._state_pub = self.create_publisher(JointState, STATE_TOPIC, STATE_QOS)
        self._sim_clock = ClockPublisher(self)
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                               DIAGNOSTICS_QOS)
        self._ack_pub = self.create_publisher(Float64MultiArray, HIT_ACK_TOPIC, HIT_ACK_QOS)
        self.create_subscription(Float64, SPEED_TOPIC, self._on_speed, SPEED_QOS)
        self.create_subscription(Float64MultiArray, HIT_TOPIC, self._on_hit, HIT_QOS)
        # RESET_SERVICE under the default node name; '~/' follows a remapped one
        self.create_service(Trigger, '~/reset', self._on_reset)

        self._state_tpl = state_template()

        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._wall_last = time.monotonic()
        self._budget = 0.0                          # samples owed to the pacing (fractional)
        self._hold = StartHold(self, self._imu_pub, IMU_TOPIC, v['wait_for_subscribers'])
        if self._publish_clock:
            self._sim_clock.publish(self._sim.t)
        self._timer = self.create_timer(TICK_S, self._tick, clock=steady)
        self._diag_timer = self.create_timer(DIAG_PERIOD_S, self._publish_diagnostics,
                                             clock=steady)
        self.get_logger().info(
            f'caster_sim: case {v["case"]}, {self._rate} Hz Imu on {IMU_TOPIC}, '
            f'real_time_factor {self._rtf:g}, publish_clock {self._publish_clock}')

    # -- parameters ---------------------------------------------------------------------
    def _on_params(self, changed: Mapping[str, Any]) -> None:
        v = self._params.values
        if set(changed) & (set(PHYSICAL) | {'case'}):
            self._sim.params = caster_params_from(v)   # from the current time on
            self.get_logger().info(
                'parameters changed: ' + ', '.join(f'{k}={changed[k]}' for k in changed))
        if 'imu_rate_hz' in changed:
            self._rebuild_simulator(int(v['imu_rate_hz']))
        if 'state_rate_hz' in changed:
            self._state_period = 1.0 / v['state_rate_hz']
        if 'real_time_factor' in changed:
            self._rtf = float(v['real_time_factor'])
        if 'publish_clock' in changed:
            self._publish_clock = bool(v['publish_clock'])
        if set(changed) & {'accel_noise_std', 'gyro_noise_std', 'noise_seed'}:
            self._set_noise(v, reseed='noise_seed' in changed)

    def _rebuild_simulator(self, rate: int) -> None:
        old = self._sim
        sim = Simulator(old.params, dt_out=1.0 / rate, t0=old.t, z0=old.state)
        sim.torque = old.torque
        for pulse in old.pending_pulses:
            sim.schedule_pulse(pulse)
        self._sim, self._rate, self._budget = sim, rate, 0.0

    def _set_noise(self, v: Mapping[str, Any], reseed: bool = True) -> None:
        self._noise.configure(v, reseed)
        self._imu_tpl = imu_template(self._noise.accel_std ** 2, self._noise.gyro_std ** 2)

    # -- inputs -------------------------------------------------------------------------
    def _on_speed(self, msg: Float64) -> None:
        v = msg.data
        if not (math.isfinite(v) and 0.0 <= v <= SPEED_MAX_MPS):
            self.get_logger().warning(
                f'ignored roller speed {v} m/s on {SPEED_TOPIC}: allowed [0, '
                f'{SPEED_MAX_MPS:g}] m/s', throttle_duration_sec=5.0)
            return
        self._speed_target = float(v)

    def _on_hit(self, msg: Float64MultiArray) -> None:
        """Schedule the pulse of a hit, or reject it; answer on /caster_sim/hit_ack."""
        now = self._sim.t
        ack = judge_hit(msg.data, now, running=self._failure is None)
        if ack.applied:     # judge_hit checked it against PULSE_SPECS
            self._sim.schedule_pulse(HalfSinePulse(t_start=ack.t_applied, peak=ack.peak,
                                                   duration=ack.duration))
        self._ack_pub.publish(encode_ack(ack))
        if not ack.applied:
            self._rejected_hits += 1
            self._late_hit_wall = time.monotonic()     # WARN on /diagnostics for a while
            self._last_event = ack.reason
            self.get_logger().warning(ack.reason)
            self._publish_diagnostics()
            return
        self._hits += 1
        if ack.status == ACK_APPLIED_LATE:
            self._late_hits += 1
            self._late_hit_wall = time.monotonic()
            self._last_event = ack.reason
            self.get_logger().warning(self._last_event)
            self._publish_diagnostics()
        else:
            self.get_logger().info(
                f'hit {ack.hit_id:.0f} scheduled: {ack.peak:g} N half-sine, '
                f'{ack.duration * 1e3:g} ms at t={ack.t_applied:.6f} s')

    def _on_reset(self, request, response):
        was = self._failure
        self._sim.reset(t0=self._t_pub)   # straight running, from the last published sample
        self._failure = None
        self._budget = 0.0
        self._wall_last = time.monotonic()
        response.success = True
        response.message = (f'reset to straight running at t={self._t_pub:.6f} s'
                            + (f' (cleared: {was})' if was else ''))
        self.get_logger().info(response.message)
        self._last_event = response.message
        self._publish_diagnostics()
        return response

    # -- pacing and publishing ----------------------------------------------------------
    def _tick(self) -> None:
        self._advance()
        # On every tick, also while holding or diverged: silence means no simulator.
        if self._publish_clock:
            self._sim_clock.publish(self._t_pub)

    def _advance(self) -> None:
        wall = time.monotonic()
        if self._failure is not None or self._hold.holding():
            self._wall_last = wall
            return
        self._budget += (wall - self._wall_last) * self._rtf * self._rate
        self._wall_last = wall
        n = chunk_samples(self._budget, self._rtf, self._rate)
        if n <= 0:
            return
        v0, v1 = self._speed_now, self._speed_target
        try:
            traj = self._sim.advance(n, v0, v1)
        except SimulationDiverged as e:
            self._diverged(str(e))
            return
        self._budget -= n
        k = len(traj)
        if k:
            good = self._publish_chunk(traj)
            if good < k:
                self._diverged(f'non-finite output at t={traj.t[good]:.6f} s')
                return
        if k < n:
            self._diverged(self._sim.failure or f'integration stopped after {k} of {n} samples')
            return
        self._speed_now = v1
        self._lag_s = self._budget / (self._rtf * self._rate) + (time.monotonic() - wall)
        self._max_lag_s = max(self._max_lag_s, self._lag_s)
        behind = self._lag_s > LAG_WARN_S
        if behind != self._behind:
            self._behind = behind
            if behind:
                self.get_logger().warning(
                    f'falling behind real_time_factor {self._rtf:g}: {self._lag_s:.3f} s '
                    'of wall time late; catching up (no sample is skipped)')
            self._publish_diagnostics()

    def _publish_chunk(self, traj) -> int:
        """Publish Imu (and state) for the finite prefix of ``traj``; returns its length."""
        n = len(traj)
        finite = np.isfinite(np.column_stack([
            traj.t, traj.y_A, traj.theta, traj.y_A_dot, traj.theta_dot, traj.y_A_ddot,
            traj.beta, traj.F_C, traj.F_ax, traj.F_ay, traj.speed])).all(axis=1)
        good = n if finite.all() else int(np.argmin(finite))
        if good == 0:
            return 0
        if good < n:
            traj = Trajectory(**{f: getattr(traj, f)[:good] for f in _TRAJ_FIELDS})
        acc = np.empty((good, 3))
        acc[:, :2] = traj.a_caster
        acc[:, 2] = GRAVITY_MPS2
        gyro = np.zeros((good, 3))
        gyro[:, 2] = traj.theta_dot
        acc, gyro = self._noise.add(acc, gyro)
        rows = self._imu_tpl.encode(good, stamp=stamps(traj.t), acc=acc, gyro=gyro)
        publish = self._imu_pub.publish
        for row in rows:
            publish(row.tobytes())
        self._published += good
        self._publish_states(traj, self._t_pub)
        self._t_pub = float(traj.t[-1])
        return good

    def _publish_states(self, traj, t_prev: float) -> None:
        """The samples that reach the next multiple of 1/state_rate_hz on /caster/state."""
        eps = 0.25 / self._rate
        k = np.floor((np.concatenate([[t_prev], traj.t]) + eps) / self._state_period)
        i = np.nonzero(np.diff(k) > 0)[0]
        if not i.size:
            return
        m = i.size
        zeros = np.zeros(m)
        rows = self._state_tpl.encode(
            m, stamp=stamps(traj.t[i]),
            position=np.column_stack([traj.theta[i], traj.y_A[i], traj.beta[i], zeros]),
            velocity=np.column_stack([traj.theta_dot[i], traj.y_A_dot[i],
                                      np.full(m, math.nan), traj.speed[i]]),
            effort=np.column_stack([zeros, traj.F_ay[i], traj.F_C[i], traj.F_ax[i]]))
        for row in rows:
            self._state_pub.publish(row.tobytes())

    def finish(self) -> None:
        """On SIGINT/SIGTERM, after the last tick: the final /clock (the stamp of the last
        published Imu sample), and the samples delivered before the node goes, so that a
        recorder can prove its bag's end complete."""
        if self._publish_clock:
            self._sim_clock.publish(self._t_pub)
        for pub in (self._imu_pub, self._state_pub, self._sim_clock.publisher):
            pub.wait_for_all_acked(Duration(seconds=FINISH_ACK_TIMEOUT_S))

    def _diverged(self, reason: str) -> None:
        self._failure = reason
        self.get_logger().error(
            f'simulation diverged, integration stopped: {reason}; call {RESET_SERVICE}')
        self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        st = DiagnosticStatus(name=NODE_NAME, hardware_id=NODE_NAME)
        if self._failure is not None:
            st.level, st.message = DiagnosticStatus.ERROR, f'diverged: {self._failure}'
        elif self._behind:
            st.level = DiagnosticStatus.WARN
            st.message = f'falling behind real time: lag {self._lag_s:.3f} s'
        elif time.monotonic() - self._late_hit_wall < LATE_HIT_WARN_S:
            st.level, st.message = DiagnosticStatus.WARN, self._last_event
        else:
            st.level, st.message = DiagnosticStatus.OK, 'running'
        p = self._sim.params
        values = {
            'state': 'diverged' if self._failure is not None else 'running',
            'sim_time_s': f'{self._t_pub:.6f}',
            'speed_mps': f'{self._speed_now:.6g}',
            'speed_target_mps': f'{self._speed_target:.6g}',
            'real_time_factor': f'{self._rtf:g}',
            'imu_rate_hz': str(self._rate),
            'lag_s': f'{self._lag_s:.6f}',
            'max_lag_s': f'{self._max_lag_s:.6f}',
            'imu_published': str(self._published),
            'hits': str(self._hits),
            'late_hits': str(self._late_hits),
            'rejected_hits': str(self._rejected_hits),
            'pending_pulses': str(len(self._sim.pending_pulses)),
            'case': str(p.case) if p.case is not None else 'custom',
            'last_event': self._last_event,
            'reason': self._failure or '',
        }
        st.values = [KeyValue(key=k, value=val) for k, val in values.items()]
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(arr)
        self._max_lag_s = self._lag_s


def main(args=None) -> int:
    """Entry point (``ros2 run``): spin until Ctrl-C or shutdown (then the final /clock);
    2 on a bad parameter."""
    return run_node(CasterSimNode, NODE_NAME, args, finish=True)


if __name__ == '__main__':
    raise SystemExit(main())
