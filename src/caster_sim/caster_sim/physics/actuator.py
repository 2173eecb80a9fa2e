"""The swivel actuator and its controller: a torque T about the swivel axis A, eq. (1).

The actuator turns a torque command u(t) into the torque T(t) applied about A, the ``+ T``
term of eq. (1):

    T_dot = omega_b (sat(u(t - tau)) - T),    omega_b = 2 pi f_b

with a pure delay ``tau`` [s] (transport: sensing, DDS, computation), a saturation at the
torque limit [N m] and a first-order lag of bandwidth f_b [Hz]. ``inf`` bandwidth (no lag),
``inf`` limit and zero delay make the ideal actuator T = u, the default.

The controller is the damper proposed at the end of the paper: velocity feedback on the
yaw rate, optionally PD on the yaw angle, ``u = -g theta_dot - k_theta theta``.

On the ROS bench the controller is digital: the simulator applies the command computed from
the sample at t from t + ``loop_delay_s`` on, held for one control period P (the swivel
loop of caster_sim.ros.swivel_loop). Its continuous-time equivalent
(:func:`digital_loop_equivalent`) is the pure delay ``loop_delay_s + P/2`` before the
actuator: a zero-order hold acts, at the frequencies of shimmy, as half a period of delay
(its gain sinc(omega P / 2) differs from 1 by (omega P)^2 / 24, 0.09 % at 23 Hz and 1 kHz).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .params import ParameterError, ParamSpec

# The torques about A the model takes, external or commanded [N m]: far beyond what turns a
# hand-cart caster's swivel (its c_A and N_W are hundredths of a N m), so no real controller
# is refused. Within it the integrator follows the swivel up to some 1e4 to 1e5 rad/s; a
# torque that spins it faster ends the run as diverged, with the reason (integrator.py,
# WORK_DEBT). A command beyond is refused: it is a fault (units, a corrupt message), not
# an actuator's saturation.
TORQUE_SPEC = ParamSpec('N*m', 'torque about the swivel axis A', -1.0e3, 1.0e3, '(1)')

# The shortest pure delay [s] other than none: the integrator's steps are no longer than the
# delay (the delayed command is then always in the past), so 1e-9 s would take 1e9 steps per
# simulated second; 10 us is far below any digital loop's (a period of a 10 kHz loop).
DELAY_MIN_S = 1.0e-5

SPECS: dict[str, ParamSpec] = {
    'torque_limit_nm': ParamSpec('N*m', 'largest torque the actuator applies (inf: none)',
                                 0.0, math.inf, '(1)', True),
    'bandwidth_hz': ParamSpec('Hz', 'first-order bandwidth of the actuator (inf: no lag)',
                              0.0, math.inf, '(1)', True),
    'delay_s': ParamSpec('s', 'pure delay from command to torque (0, or at least 1e-05)', 0.0,
                         0.1, '(1)'),
    'loop_delay_s': ParamSpec('s', 'declared loop delay: a torque command acts this long '
                              'after the stamp of the Imu sample it answers', 0.0, 0.05, '(1)'),
    'gain': ParamSpec('N*m*s/rad', 'velocity feedback gain g on theta_dot', 0.0, 100.0,
                      '(1)'),
    'yaw_gain': ParamSpec('N*m/rad', 'proportional gain k_theta on theta', 0.0, 1000.0,
                          '(1)'),
}


LOOP_DELAY_DEFAULT_S = 1.0e-3   # one Imu sample at the default 1 kHz


def check_value(name: str, value) -> float:
    """SPECS[name].check, letting inf through where the range is unbounded ('none').

    A delay_s above 0 must be at least DELAY_MIN_S.
    """
    spec = SPECS[name]
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f'{name}={value!r} is not a number') from None
    if x == math.inf and spec.high == math.inf:
        return x
    x = spec.check(name, x)
    if name == 'delay_s' and 0.0 < x < DELAY_MIN_S:
        raise ParameterError(f'delay_s={x!r} s is shorter than the shortest delay modelled, '
                             f'{DELAY_MIN_S:g} s (0 for none)')
    return x


@dataclass(frozen=True)
class Actuator:
    """Torque actuator about A (module doc); validated on construction, ideal by default.

    Attributes:
        torque_limit_nm: saturation of the applied torque [N m], inf for none.
        bandwidth_hz: first-order bandwidth f_b [Hz], inf for no lag.
        delay_s: pure delay tau [s], 0 to 0.1.
    """

    torque_limit_nm: float = math.inf
    bandwidth_hz: float = math.inf
    delay_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ('torque_limit_nm', 'bandwidth_hz', 'delay_s'):
            object.__setattr__(self, name, check_value(name, getattr(self, name)))

    @property
    def has_lag(self) -> bool:
        """True where the lag state T is part of the dynamics (finite bandwidth)."""
        return math.isfinite(self.bandwidth_hz)

    @property
    def omega_b(self) -> float:
        """Lag corner 2 pi f_b [rad/s]."""
        return 2.0 * math.pi * self.bandwidth_hz


@dataclass(frozen=True)
class DamperGains:
    """Swivel damper ``u = -g theta_dot - k_theta theta`` [N m] (module doc).

    Attributes:
        gain: velocity feedback g [N m s/rad]; with an ideal actuator it adds to c_A.
        yaw_gain: proportional gain k_theta on the yaw angle [N m/rad].
    """

    gain: float = 0.0
    yaw_gain: float = 0.0

    def __post_init__(self) -> None:
        for name in ('gain', 'yaw_gain'):
            object.__setattr__(self, name, check_value(name, getattr(self, name)))

    def row(self) -> np.ndarray:
        """K with u = K z on z = [y_A, theta, y_A_dot, theta_dot]."""
        return np.array([0.0, -self.yaw_gain, 0.0, -self.gain])

    def command(self, theta: float, theta_dot: float, limit: float = math.inf) -> float:
        """Return u [N m] for yaw theta [rad], yaw rate theta_dot [rad/s], clipped to +-limit."""
        u = -self.gain * theta_dot - self.yaw_gain * theta
        return min(max(u, -limit), limit)


class ActuatorLine:
    """The actuator in discrete time: one torque per control period of ``period`` [s].

    The command u is held over each period (zero-order hold, as a digital controller's
    output); the actuator saturates it, delays it by ``delay_s`` (any value: a period is
    split where the delayed command changes) and lags it by the first-order filter, all
    exactly (module doc). :meth:`step` returns the mean torque over the period, which the
    Simulator applies as a constant: the same impulse as the continuous T(t).
    """

    def __init__(self, actuator: Actuator, period: float):
        if not (math.isfinite(period) and period > 0.0):
            raise ParameterError(f'control period={period!r} s must be finite and > 0')
        self.actuator = actuator
        self.period = float(period)
        ratio = actuator.delay_s / self.period
        self._whole = int(math.floor(ratio + 1e-9))       # whole periods of delay
        self._frac = max(0.0, ratio - self._whole)         # the rest, as a fraction
        self._queue = [0.0] * (self._whole + 2)            # held commands, oldest first
        self.torque = 0.0                                  # lag state T at the period end

    def step(self, u: float) -> float:
        """Advance one period with command ``u`` [N m]; the mean applied torque [N m]."""
        lim = self.actuator.torque_limit_nm
        self._queue.append(min(max(float(u), -lim), lim))
        del self._queue[0]
        older, newer = self._queue[0], self._queue[1]
        pieces = ((self._frac * self.period, older), ((1.0 - self._frac) * self.period, newer))
        if not self.actuator.has_lag:
            self.torque = newer
            return sum(h * x for h, x in pieces) / self.period
        wb = self.actuator.omega_b
        impulse = 0.0
        for h, x in pieces:
            if h <= 0.0:
                continue
            a = math.exp(-wb * h)
            # T = x + (T0 - x) e^{-wb t}: exact over the piece, and its integral
            impulse += x * h + (self.torque - x) * (1.0 - a) / wb
            self.torque = x + (self.torque - x) * a
        return impulse / self.period


def digital_loop_equivalent(actuator: Actuator, loop_delay_s: float,
                            period_s: float) -> Actuator:
    """Return the actuator of the continuous loop equivalent to the digital one (module doc).

    ``actuator`` with ``loop_delay_s`` [s] and half the control period ``period_s`` [s]
    added to its delay: the offline model (``simulate(..., actuator=...)``, the linear
    theory of caster_sim.physics.closed_loop) of a controller in the simulator's loop.
    Raises ParameterError when the sum exceeds the delay the offline model takes.
    """
    loop_delay_s = check_value('loop_delay_s', loop_delay_s)
    if not (math.isfinite(period_s) and period_s > 0.0):
        raise ParameterError(f'control period={period_s!r} s must be finite and > 0')
    delay = actuator.delay_s + loop_delay_s + 0.5 * period_s
    high = SPECS['delay_s'].high
    if delay > high:
        raise ParameterError(
            f'delay_s={actuator.delay_s:g} s + loop_delay_s={loop_delay_s:g} s + half the '
            f'control period {0.5 * period_s:g} s = {delay:g} s exceeds the {high:g} s the '
            'offline model takes')
    return Actuator(actuator.torque_limit_nm, actuator.bandwidth_hz, delay)
