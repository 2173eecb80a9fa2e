"""What sim_node publishes of a simulated chunk: the Imu samples and the /caster/state.

Imu conventions (REP-145): ``linear_acceleration`` [m/s^2] is the acceleration of the
swivel axis A in the caster frame plus +g on z, ``angular_velocity`` [rad/s] has the yaw
rate on z, orientation is not measured (``orientation_covariance[0] = -1``). The other two
covariances are diagonal ``accel_noise_std**2`` / ``gyro_noise_std**2``; with the default
std 0 (exact simulation, no noise added) they are all zero, which REP-145 / Imu.msg read
as "covariance unknown". Messages are CDR rows of caster_sim.ros.cdr templates.

``/caster/state`` (JointState, names contract.STATE_NAMES) carries, at ``state_rate_hz``:
position [theta, y_A, beta, 0], velocity [theta_dot, y_A_dot, nan, roller speed], effort
[applied swivel torque T (N m), F_ay, F_C, F_ax].
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping

import numpy as np

from caster_sim.physics.params import GRAVITY_MPS2
from caster_sim.physics.simulate import Trajectory
from caster_sim.ros.cdr import imu_template, state_template
from caster_sim.ros.contract import TORQUE_EFFORT_INDEX
from caster_sim.ros.pacing import SensorNoise, stamps

_TRAJ_FIELDS = [f.name for f in dataclasses.fields(Trajectory)]
# a sample is published only when all of these are finite
_CHECKED = ('y_A', 'theta', 'y_A_dot', 'theta_dot', 'y_A_ddot', 'beta', 'F_C', 'F_ax', 'F_ay',
            'speed')


class SampleWriter:
    """Publishes the finite prefix of each chunk on the Imu and state publishers."""

    def __init__(self, imu_pub, state_pub, values: Mapping[str, Any]):
        self._imu_pub, self._state_pub = imu_pub, state_pub
        self._noise = SensorNoise(values)
        self._state_tpl = state_template()
        self.set_noise(values)
        self.set_rates(int(values['imu_rate_hz']), int(values['state_rate_hz']))
        self.published = 0

    def set_rates(self, imu_rate_hz: int, state_rate_hz: int) -> None:
        """Set the sample rate and the state rate [Hz]."""
        self._rate, self._state_period = imu_rate_hz, 1.0 / state_rate_hz

    def set_noise(self, values: Mapping[str, Any], reseed: bool = True) -> None:
        """Take new noise std (and seed); the covariances of the template follow."""
        self._noise.configure(values, reseed)
        self._imu_tpl = imu_template(self._noise.accel_std ** 2, self._noise.gyro_std ** 2)

    def publish(self, traj: Trajectory, torque: np.ndarray, t_prev: float) -> int:
        """Publish Imu (and state) for the finite prefix of ``traj``; return the prefix's length.

        Its samples follow the one at ``t_prev`` [s]; ``torque`` is the swivel torque applied at
        each sample [N m].
        """
        n = len(traj)
        finite = np.isfinite(traj.t)
        for name in _CHECKED:
            finite &= np.isfinite(getattr(traj, name))
        good = n if finite.all() else int(np.argmin(finite))
        if good == 0:
            return 0
        if good < n:
            traj = Trajectory(**{f: getattr(traj, f)[:good] for f in _TRAJ_FIELDS})
        a = traj.a_caster
        acc = [a[:, 0], a[:, 1], GRAVITY_MPS2]
        gyro = [0.0, 0.0, traj.theta_dot]
        if self._noise.active:
            acc, gyro = self._noise.add(np.column_stack(np.broadcast_arrays(*acc)),
                                        np.column_stack(np.broadcast_arrays(*gyro)))
        rows = self._imu_tpl.encode(good, stamp=stamps(traj.t), acc=acc, gyro=gyro)
        publish = self._imu_pub.publish
        for row in rows:
            publish(row.tobytes())
        self.published += good
        self._publish_states(traj, torque[:good], t_prev)
        return good

    def _publish_states(self, traj, torque, t_prev: float) -> None:
        """Publish on /caster/state the samples that reach the next multiple of 1/state_rate_hz."""
        eps = 0.25 / self._rate
        if (math.floor((traj.t[-1] + eps) / self._state_period)
                == math.floor((t_prev + eps) / self._state_period)):
            return                          # no multiple reached (most one-sample chunks)
        k = np.floor((np.concatenate([[t_prev], traj.t]) + eps) / self._state_period)
        i = np.nonzero(np.diff(k) > 0)[0]
        effort = [0.0, traj.F_ay[i], traj.F_C[i], traj.F_ax[i]]
        effort[TORQUE_EFFORT_INDEX] = torque[i]
        rows = self._state_tpl.encode(
            i.size, stamp=stamps(traj.t[i]),
            position=[traj.theta[i], traj.y_A[i], traj.beta[i], 0.0],
            velocity=[traj.theta_dot[i], traj.y_A_dot[i], math.nan, traj.speed[i]],
            effort=effort)
        for row in rows:
            self._state_pub.publish(row.tobytes())
