"""Node ``/swivel_rig`` (``ros2 run caster_sim swivel_rig_node``): the swivel pendulum rig.

A thin adapter over :class:`caster_sim.physics.swivel_rig.RigSimulator` (Ioi et al.,
Sec. IV-A, Fig. 5; docs/model.md, "The swivel pendulum rig"), on the pattern of sim_node:

* paced against the wall clock at ``real_time_factor`` (a steady timer advances the rig by
  the elapsed wall time in whole samples, the rest carried over; no sample is skipped),
  every sample published as one ``sensor_msgs/Imu`` on ``/swivel_rig/imu`` (stamp =
  simulated time), built with the CDR templates of caster_sim.ros.cdr; ``/clock`` after
  every chunk when ``publish_clock``;
* the pendulum is held at ``release_angle`` until ``/swivel_rig/release``
  (``std_srvs/Trigger``) lets it go at the current simulated time, from rest; a release
  while it swings lifts it back to ``release_angle`` first;
* ``/swivel_rig/geometry`` (``std_msgs/String``, transient local): the rig's geometry as
  JSON (m_P, l_P, I_P, r_s, release_angle, W, l_N: what an experimenter knows of the rig,
  not the friction it measures), so a recorded bag says which rig it came from;
* ``/diagnostics``, status ``swivel_rig``: ``state`` held / swinging / resting, with
  ``released_at_s``, ``rest_at_s`` (simulated time the pendulum stopped for good), ``turns``;
* every parameter declared with a descriptor and validated (``ros_params``); the noise
  parameters are sim_node's, and the noise generators restart at every release, so the
  same ``noise_seed`` gives the same noise on every swing.

Imu (REP-145), frame ``swivel_rig_pendulum`` on the pendulum at the radius r_s: x
tangential, y along the swivel axis, z along the pendulum towards the axis;
``linear_acceleration`` = (f_x, 0, f_z) of eq. (R2) (+g on z at rest, hanging),
``angular_velocity`` = (0, phi_dot, 0); orientation not measured; covariances diagonal
``accel_noise_std**2`` / ``gyro_noise_std**2`` (zero: exact simulation, "unknown").
"""

from __future__ import annotations

import json
from typing import Any, Mapping

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import Imu
from std_msgs.msg import String
from std_srvs.srv import Trigger

from caster_sim.physics.swivel_rig import (ALL_SPECS, FRAME_ID, GEOMETRY, RigParams,
                                           RigSimulator)
from caster_sim.ros.contract import (DIAGNOSTICS_QOS, DIAGNOSTICS_TOPIC, IMU_QOS,
                                     RIG_GEOMETRY_QOS, RIG_GEOMETRY_TOPIC, RIG_IMU_TOPIC,
                                     RIG_NODE, SERVICE_QOS)
from caster_sim.ros.cdr import imu_template
from caster_sim.ros.pacing import (TICK_S, ClockPublisher, Pacer, SensorNoise, StartHold,
                                   pacing_declarations, stamps)
from caster_sim.ros.ros_params import Decl, ValidatedParameters, int_descriptor, \
    spec_descriptor
from caster_sim.ros.spin import run_node

NODE_NAME = RIG_NODE
IMU_TOPIC = RIG_IMU_TOPIC
DIAG_PERIOD_S = 1.0


def declarations() -> list[Decl]:
    """Return every parameter of the rig node, in declaration order."""
    defaults = RigParams().as_dict()
    decls = [Decl(name, defaults[name], spec_descriptor(spec), spec.check)
             for name, spec in ALL_SPECS.items()]
    decls += [
        Decl('imu_rate_hz', 1000, int_descriptor(
            f'samples per simulated second on {IMU_TOPIC} (one Imu per sample)', 'Hz', 10,
            10000)),
        Decl('wait_for_subscribers', 0, int_descriptor(
            f'hold the simulation at its start until {IMU_TOPIC} has this many subscribers '
            '(caster-bench rig sets it so that the recorder misses no sample)', '1', 0, 100)),
    ]
    return decls + pacing_declarations()     # as sim_node declares them


def rig_params_from(values: Mapping[str, Any]) -> RigParams:
    """Build the RigParams of a set of parameter values (raises ParameterError)."""
    return RigParams(**{name: float(values[name]) for name in ALL_SPECS})


def _validate(candidate: Mapping[str, Any], changed: Mapping[str, Any]) -> None:
    rig_params_from(candidate)


class SwivelRigNode(Node):
    """``/swivel_rig``: paces the RigSimulator and publishes its accelerometer."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self._params = ValidatedParameters(self, declarations(), validate=_validate,
                                           on_change=self._on_params)
        self._params.validate_all()
        v = self._params.values
        warm = RigSimulator(rig_params_from(v))    # load the JIT code before pacing
        warm.release()
        warm.advance(np.array([1e-3]))
        self._sim = RigSimulator(rig_params_from(v))
        self._rate = int(v['imu_rate_hz'])
        self._pacer = Pacer(v['real_time_factor'], self._rate)
        self._publish_clock = bool(v['publish_clock'])
        self._noise = SensorNoise(v)
        self._set_noise(v)
        self._published = 0
        self._last_event = ''
        self._k = 0                                 # index of the last published sample
        self._t0 = 0.0                              # time of sample 0 at this rate

        self._imu_pub = self.create_publisher(Imu, IMU_TOPIC, IMU_QOS)
        self._sim_clock = ClockPublisher(self)
        self._diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC,
                                               DIAGNOSTICS_QOS)
        self._geo_pub = self.create_publisher(String, RIG_GEOMETRY_TOPIC, RIG_GEOMETRY_QOS)
        self.create_service(Trigger, '~/release', self._on_release, qos_profile=SERVICE_QOS)
        self._publish_geometry()

        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._hold = StartHold(self, self._imu_pub, IMU_TOPIC, v['wait_for_subscribers'])
        if self._publish_clock:
            self._sim_clock.publish(self._sim.t)
        self.create_timer(TICK_S, self._tick, clock=steady)
        self.create_timer(DIAG_PERIOD_S, self._publish_diagnostics, clock=steady)
        self.get_logger().info(
            f'swivel_rig: {self._rate} Hz Imu on {IMU_TOPIC}, real_time_factor '
            f'{self._pacer.rtf:g}; '
            f'held at {self._sim.params.release_angle:g} rad until {NODE_NAME}/release')

    # -- parameters ---------------------------------------------------------------------
    def _on_params(self, changed: Mapping[str, Any]) -> None:
        v = self._params.values
        if set(changed) & set(ALL_SPECS):
            self._sim.params = rig_params_from(v)       # from the current time on
            self._publish_geometry()
            self.get_logger().info(
                'parameters changed: ' + ', '.join(f'{k}={changed[k]}' for k in changed))
        if 'imu_rate_hz' in changed:
            self._rate, self._t0, self._k = int(v['imu_rate_hz']), self._sim.t, 0
            self._pacer.restart(self._rate)
        if 'real_time_factor' in changed:
            self._pacer.rtf = float(v['real_time_factor'])
        if 'publish_clock' in changed:
            self._publish_clock = bool(v['publish_clock'])
        if set(changed) & {'accel_noise_std', 'gyro_noise_std', 'noise_seed'}:
            self._set_noise(v, reseed='noise_seed' in changed)

    def _set_noise(self, v: Mapping[str, Any], reseed: bool = True) -> None:
        self._noise.configure(v, reseed)
        self._imu_tpl = imu_template(self._noise.accel_std ** 2, self._noise.gyro_std ** 2,
                                     FRAME_ID)

    def _publish_geometry(self) -> None:
        p = self._sim.params
        self._geo_pub.publish(String(data=json.dumps({k: getattr(p, k) for k in GEOMETRY})))

    # -- the release --------------------------------------------------------------------
    def _on_release(self, request, response):
        sim = self._sim
        was = 'swinging' if not sim.held and sim.t_rest is None else None
        sim.release()                                  # at the last published sample
        # the same seed gives the same noise on every swing, whenever it is released
        self._set_noise(self._params.values, reseed=True)
        response.success = True
        response.message = (f'released at t={sim.t:.6f} s from release_angle='
                            f'{sim.params.release_angle:g} rad'
                            + (' (it was still swinging: lifted back first)' if was else ''))
        if sim.t_rest is not None:
            response.message += ': it stays, the gravity moment is inside the friction band'
        self._last_event = response.message
        self.get_logger().info(response.message)
        self._publish_diagnostics()
        return response

    # -- pacing and publishing ----------------------------------------------------------
    def _tick(self) -> None:
        if self._hold.holding():
            self._pacer.hold()
            return
        n = self._pacer.chunk()
        if n <= 0:
            return
        k = self._k + np.arange(1, n + 1)
        was_resting = self._sim.t_rest
        traj = self._sim.advance(self._t0 + k / self._rate)
        self._k += n
        self._pacer.spent(n)
        acc = traj.accel
        gyro = np.zeros((n, 3))
        gyro[:, 1] = traj.phi_dot
        acc, gyro = self._noise.add(acc, gyro)
        publish = self._imu_pub.publish
        for row in self._imu_tpl.encode(n, stamp=stamps(traj.t), acc=acc, gyro=gyro):
            publish(row.tobytes())
        self._published += n
        if self._publish_clock:
            self._sim_clock.publish(self._sim.t)
        if self._sim.t_rest is not None and was_resting is None:
            self._last_event = f'the pendulum stopped for good at t={self._sim.t_rest:.6f} s'
            self.get_logger().info(self._last_event)
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        sim = self._sim
        state = 'held' if sim.held else ('resting' if sim.t_rest is not None else 'swinging')
        st = DiagnosticStatus(name=NODE_NAME, hardware_id=NODE_NAME,
                              level=DiagnosticStatus.OK, message=state)

        def num(x):
            return '' if x is None else f'{x:.6f}'
        values = {'state': state, 'sim_time_s': f'{sim.t:.6f}',
                  'released_at_s': num(sim.t_release), 'rest_at_s': num(sim.t_rest),
                  'turns': str(sim.turns), 'angle_rad': f'{sim.phi:.6g}',
                  'imu_rate_hz': str(self._rate), 'imu_published': str(self._published),
                  'real_time_factor': f'{self._pacer.rtf:g}', 'last_event': self._last_event}
        st.values = [KeyValue(key=k, value=val) for k, val in values.items()]
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(arr)


def main(args=None) -> int:
    """Entry point (``ros2 run``): spin until Ctrl-C or shutdown; 2 on a bad parameter."""
    return run_node(SwivelRigNode, NODE_NAME, args)


if __name__ == '__main__':
    raise SystemExit(main())
