"""Running the caster model: an incremental :class:`Simulator` and one-shot :func:`simulate`.

The problem (parameters, inputs) is kept apart from the solver
(:mod:`caster_sim.physics.integrator`), as in scipy's ``integrate._ivp``. Both entry
points produce a :class:`Trajectory`: one row per output sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Iterable

import numpy as np

from . import integrator
from .actuator import TORQUE_SPEC, Actuator, DamperGains
from .inputs import HalfSinePulse, Profile
from .model import N_OUT, O_BETA, O_FAX, O_FAY, O_FC, O_THDD, O_YDD, pack
from .params import CasterParams, ParameterError, ParamSpec, SPEED_MAX_MPS

DT_OUT_DEFAULT = 1.0e-3   # 1 kHz, the accelerometer's rate
H_MAX_DEFAULT = 2.0e-3    # largest internal step; convergence is shown in the tests

_SPEED = ParamSpec('m/s', 'roller speed', 0.0, SPEED_MAX_MPS)
_DT = ParamSpec('s', 'output interval', 1.0e-5, 1.0, low_open=True)
_H = ParamSpec('s', 'largest internal step', 1.0e-6, 1.0e-2, low_open=True)


class SimulationDiverged(RuntimeError):
    """The integration stopped (the message says why and where); reset to go on."""


@dataclass
class Trajectory:
    """Samples of one run, all arrays of the same length (SI units, treadmill frame).

    t [s]; y_A [m] lateral deflection of A; theta [rad] yaw; y_A_dot [m/s];
    theta_dot [rad/s]; y_A_ddot [m/s^2] lateral acceleration of A (treadmill frame);
    theta_ddot [rad/s^2]; beta [rad] slip angle, eq. (2); F_C [N] cornering force,
    eq. (3); F_ax [N] force of the cart holding A; F_ay [N] lateral force on A, eq. (4)
    plus the pendulum; speed [m/s] roller speed; torque [N m] applied about the swivel
    axis A (the external torque plus the damper's, eq. (1)).
    """

    t: np.ndarray
    y_A: np.ndarray
    theta: np.ndarray
    y_A_dot: np.ndarray
    theta_dot: np.ndarray
    y_A_ddot: np.ndarray
    theta_ddot: np.ndarray
    beta: np.ndarray
    F_C: np.ndarray
    F_ax: np.ndarray
    F_ay: np.ndarray
    speed: np.ndarray
    torque: np.ndarray

    def __len__(self) -> int:
        return len(self.t)

    @property
    def a_treadmill(self) -> np.ndarray:
        """Acceleration of A in the treadmill frame, (N, 2) [m/s^2].

        The cart holds A in x, so the x component is zero on the treadmill.
        """
        return np.column_stack([np.zeros_like(self.t), self.y_A_ddot])

    @property
    def a_caster(self) -> np.ndarray:
        """Acceleration of A in the caster frame (x along the wheel heading), (N, 2)."""
        s, c = np.sin(self.theta), np.cos(self.theta)
        return np.column_stack([s * self.y_A_ddot, c * self.y_A_ddot])

    @property
    def a_lateral(self) -> np.ndarray:
        """Lateral acceleration the swivel-axis accelerometer reads [m/s^2]."""
        return np.cos(self.theta) * self.y_A_ddot

    @classmethod
    def concatenate(cls, parts: Iterable['Trajectory']) -> 'Trajectory':
        """Join trajectories end to end."""
        parts = list(parts)
        return cls(**{f.name: np.concatenate([getattr(p, f.name) for p in parts])
                      for f in fields(cls)})

    @classmethod
    def _from_raw(cls, t, z, o, speed, torque) -> 'Trajectory':
        return cls(t=t, y_A=z[:, 0], theta=z[:, 1], y_A_dot=z[:, 2], theta_dot=z[:, 3],
                   y_A_ddot=o[:, O_YDD], theta_ddot=o[:, O_THDD], beta=o[:, O_BETA],
                   F_C=o[:, O_FC], F_ax=o[:, O_FAX], F_ay=o[:, O_FAY], speed=speed,
                   torque=torque)


def _initial_state(z0) -> np.ndarray:
    """[y_A, theta, y_A_dot, theta_dot] from z0 (None: straight running), validated."""
    if z0 is None:
        return np.zeros(4)
    try:
        z = np.array(z0, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        z = np.empty(0)
    if z.shape != (4,) or not np.all(np.isfinite(z)):
        raise ParameterError(
            f'z0={z0!r} must be 4 finite numbers [y_A m, theta rad, y_A_dot m/s, '
            'theta_dot rad/s]')
    return z


class Simulator:
    """The caster model advanced step by step, with inputs that change between calls.

    Used by the ROS node: each :meth:`advance` call integrates ``n`` output samples with
    the roller speed ramping linearly from ``v_start`` to ``v_end``; force pulses are
    scheduled ahead with :meth:`schedule_pulse` and act at their exact time and shape.
    """

    def __init__(self, params: CasterParams, dt_out: float = DT_OUT_DEFAULT,
                 h_max: float = H_MAX_DEFAULT, t0: float = 0.0, z0=None):
        self.dt_out = dt_out
        self.h_max = _H.check('h_max', h_max)
        self.params = params
        self.torque = 0.0
        self._pulses: list[HalfSinePulse] = []
        self.reset(t0, z0)

    @property
    def dt_out(self) -> float:
        """Return the output interval [s]."""
        return self._dt_out

    @dt_out.setter
    def dt_out(self, dt_out: float) -> None:
        """Set the output interval [s]; the next samples come from the current time on.

        The state, the scheduled pulses (one in progress too), the torque and a failure
        are kept.
        """
        self._dt_out = _DT.check('dt_out', dt_out)

    @property
    def torque(self) -> float:
        """Return the external torque about A [N m] of the next :meth:`advance` calls."""
        return self._torque

    @torque.setter
    def torque(self, torque: float) -> None:
        """Set the external torque about A [N m], within TORQUE_SPEC (ParameterError if not)."""
        self._torque = TORQUE_SPEC.check('torque', torque)

    @property
    def params(self) -> CasterParams:
        """Return the parameters in use."""
        return self._params

    @params.setter
    def params(self, params: CasterParams) -> None:
        """Set new parameters; they take effect from the current time on."""
        if not isinstance(params, CasterParams):
            raise TypeError(f'params must be CasterParams, not {type(params).__name__}')
        self._params = params
        self._p = pack(params)

    def reset(self, t0: float | None = None, z0=None) -> None:
        """Back to straight running (or ``z0``) at ``t0`` (default: now); clears a failure."""
        self.t = float(self.t if t0 is None else t0)
        self.z = _initial_state(z0)
        self.failure: str | None = None

    @property
    def state(self) -> np.ndarray:
        """[y_A, theta, y_A_dot, theta_dot] at time :attr:`t`."""
        return self.z.copy()

    def schedule_pulse(self, pulse: HalfSinePulse) -> None:
        """Apply ``pulse`` at its own start time, which must not lie in the past."""
        if pulse.t_start < self.t - 1e-12:
            raise ParameterError(
                f'pulse t_start={pulse.t_start:.6f} s lies before the simulated time '
                f'{self.t:.6f} s')
        self._pulses.append(pulse)

    @property
    def pending_pulses(self) -> tuple[HalfSinePulse, ...]:
        """Return the pulses not yet over."""
        return tuple(self._pulses)

    def advance(self, n: int, v_start: float, v_end: float | None = None) -> Trajectory:
        """Integrate ``n`` samples (dt_out apart); the speed ramps v_start -> v_end [m/s]."""
        if self.failure:
            raise SimulationDiverged(self.failure)
        n = int(n)
        if n < 0:
            raise ParameterError(f'n={n} samples must not be negative')
        v_end = v_start if v_end is None else v_end
        _SPEED.check('v_start', v_start)
        _SPEED.check('v_end', v_end)
        t_end = self.t + n * self.dt_out
        speed = Profile((self.t, t_end), (float(v_start), float(v_end))) if n else \
            Profile.constant(v_start)
        active = [p for p in self._pulses if p.t_end > self.t and p.t_start < t_end]
        traj, n_done, stats = _run(self._p, self.z, self.t, self.dt_out, n, self.h_max,
                                   speed, Profile.constant(self.torque), active)
        if n_done < n:
            self.failure = _divergence_message(self.t + n_done * self.dt_out, traj, stats,
                                               self.z)
        else:
            self.t = t_end
            self.z = np.array([traj.y_A[-1], traj.theta[-1], traj.y_A_dot[-1],
                               traj.theta_dot[-1]]) if n else self.z
        self._pulses = [p for p in self._pulses if p.t_end > self.t]
        return traj


_STOPPED = {
    integrator.STOP_NONFINITE: 'the state is no longer finite',
    integrator.STOP_SINGULAR: "the implicit step's iteration matrix is singular or not finite",
    integrator.STOP_NEWTON: (f'the implicit step did not converge, not even halved '
                             f'{integrator.MAX_HALVINGS} times'),
    integrator.STOP_BUDGET: (f'the steps became too short to go on (more than '
                             f'{integrator.WORK_PER_STEP} per largest step h_max, '
                             f'{integrator.WORK_DEBT} behind): the motion is faster than '
                             'the model can follow'),
}


def _divergence_message(t: float, traj: Trajectory, stats, z_start) -> str:
    """Say where and why the integration stopped, with the last good state."""
    why = int(stats[integrator.S_STOP])
    if len(traj):
        last = (f't={traj.t[-1]:.6f} s, theta_dot={traj.theta_dot[-1]:.4g} rad/s, '
                f'y_A_dot={traj.y_A_dot[-1]:.4g} m/s')
    else:
        last = (f'none in this call; at its start theta_dot={z_start[3]:.4g} rad/s, '
                f'y_A_dot={z_start[2]:.4g} m/s')
    return (f'integration stopped at t={t:.6f} s: {_STOPPED.get(why, f"stop code {why}")} '
            f'(last good sample: {last})')


def loop_vector(gains: DamperGains | None, actuator: Actuator | None) -> np.ndarray:
    """Pack the damper for the compiled integrator (``integrator.C_*``); LOOP_OFF without it."""
    gains = gains or DamperGains()
    actuator = actuator or Actuator()
    ctl = np.zeros(integrator.N_CTL)
    if gains.gain == 0.0 and gains.yaw_gain == 0.0:
        ctl[integrator.C_MODE] = integrator.LOOP_OFF
    elif actuator.delay_s > 0.0:
        ctl[integrator.C_MODE] = integrator.LOOP_DELAY
    elif actuator.has_lag:
        ctl[integrator.C_MODE] = integrator.LOOP_LAG
    else:
        ctl[integrator.C_MODE] = integrator.LOOP_DIRECT
    ctl[integrator.C_GAIN] = gains.gain
    ctl[integrator.C_YAW] = gains.yaw_gain
    ctl[integrator.C_LIM] = actuator.torque_limit_nm
    ctl[integrator.C_WB] = actuator.omega_b
    ctl[integrator.C_TAU] = actuator.delay_s
    return ctl


_OPEN_LOOP = loop_vector(None, None)


def _run(p, z0, t0, dt_out, n, h_max, speed: Profile, torque: Profile,
         pulses: list[HalfSinePulse], ctl=_OPEN_LOOP) -> tuple[Trajectory, int]:
    st, sv = speed.arrays()
    tt, tv = torque.arrays()
    pt = np.array([q.t_start for q in pulses], dtype=np.float64)
    pd = np.array([q.duration for q in pulses], dtype=np.float64)
    pp = np.array([q.peak for q in pulses], dtype=np.float64)
    breaks = np.unique(np.concatenate([pt, pt + pd, st, tt]))
    out_t = np.empty(n)
    out_z = np.empty((n, 4))
    out_o = np.empty((n, N_OUT))
    out_T = np.empty(n)
    stats = np.zeros(integrator.N_STATS, dtype=np.int64)
    k = integrator.integrate(np.asarray(z0, dtype=np.float64), float(t0), float(dt_out), n,
                             float(h_max), p, st, sv, tt, tv, pt, pd, pp, breaks, ctl,
                             out_t, out_z, out_o, out_T, stats)
    t = out_t[:k]
    return Trajectory._from_raw(t, out_z[:k], out_o[:k], speed(t), out_T[:k]), k, stats


def simulate(params: CasterParams, speed, duration: float = 12.0,
             pulses: Iterable[HalfSinePulse] | None = None, torque=0.0,
             dt_out: float = DT_OUT_DEFAULT, h_max: float = H_MAX_DEFAULT,
             z0=None, gains: DamperGains | None = None,
             actuator: Actuator | None = None) -> Trajectory:
    """One offline run from straight running at t = 0.

    Args:
        params: caster parameters.
        speed: roller speed [m/s]: a number, a :class:`Profile`, or (times, speeds).
        duration: simulated time [s]; samples at dt_out, 2 dt_out, ... duration.
        pulses: lateral force pulses at A; default one :class:`HalfSinePulse` (20 N,
            10 ms at 0.5 s). Pass ``[]`` for none.
        torque: external torque about the swivel axis [N m]: number or profile.
        dt_out: output interval [s]; h_max: largest internal step [s].
        z0: initial [y_A, theta, y_A_dot, theta_dot]; default zero.
        gains, actuator: the swivel damper in the loop (physics/actuator.py): its torque
            adds to ``torque``; default none (gains zero: the open loop, unchanged). Before
            t = 0 its command is held at z0's, the actuator's lag settled on it.

    Raises:
        ParameterError: a value out of its range (the message names value and limit).
        SimulationDiverged: the integration failed; the samples before are lost.
    """
    speed_p = Profile.of(speed, 'speed', _SPEED)
    torque_p = Profile.of(torque, 'torque', TORQUE_SPEC)
    duration = ParamSpec('s', 'duration', 0.0, 1.0e6, low_open=True).check('duration', duration)
    dt_out = _DT.check('dt_out', dt_out)
    h_max = _H.check('h_max', h_max)
    n = int(math.floor(duration / dt_out + 1e-9))
    pulses = [HalfSinePulse()] if pulses is None else list(pulses)
    z = _initial_state(z0)
    traj, k, stats = _run(pack(params), z, 0.0, dt_out, n, h_max, speed_p, torque_p, pulses,
                          loop_vector(gains, actuator))
    if k < n:
        raise SimulationDiverged(_divergence_message(k * dt_out, traj, stats, z))
    return traj
