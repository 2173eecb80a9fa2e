"""The swivel pendulum rig of Ioi et al., Sec. IV-A (Fig. 5): measuring c_A and mu_theta.

The caster's swivel bearing is mounted with its axis horizontal and carries a pendulum
that swings in gravity; a tunable load spring presses the bearing axially with the load W
the wheel carries on the road, so the bearing's friction is the caster's. With phi the
pendulum's angle from the downward vertical (docs/model.md, "The swivel pendulum rig"):

    J phi_ddot = -m_P g l_P sin(phi) - c_A phi_dot - sgn(phi_dot) mu_theta N_W     (R1)
    J = I_P + m_P l_P^2,   N_W = W l_N  (the caster model's reading of eq. (1))

The Coulomb moment is the exact one, not regularised: when phi_dot reaches zero the
pendulum sticks for good if the gravity moment is inside the friction band,
``m_P g l_P |sin(phi)| <= mu_theta N_W``, and swings back otherwise. The integrator
follows one smooth branch at a time (sgn = +1, -1, or stuck) with classical Runge-Kutta
steps of at most ``h_max`` and locates every zero of phi_dot by Newton iteration on the
step itself, so the stop and the reversals are events at their exact time.

The accelerometer sits on the pendulum at the radius r_s from the axis (frame
``swivel_rig_pendulum``: x tangential, y along the axis, z along the pendulum towards
the axis). It reads the specific force (REP-145: +g up at rest):

    f_x = -r_s phi_ddot - g sin(phi),   f_y = 0,   f_z = r_s phi_dot^2 + g cos(phi)   (R2)

and its gyro reads (0, phi_dot, 0). No rclpy here; ``swivel_rig_node`` is the ROS adapter.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .params import GRAVITY_MPS2, SPECS, ParameterError, ParamSpec

# The rig's own quantities; W, l_N, c_A and mu_theta are the caster's (params.SPECS).
RIG_SPECS: dict[str, ParamSpec] = {
    'm_P': ParamSpec('kg', 'mass of the pendulum', 0.0, 100.0, '(R1)', True),
    'l_P': ParamSpec('m', 'distance from the swivel axis to the pendulum mass centre',
                     0.0, 5.0, '(R1)', True),
    'I_P': ParamSpec('kg*m^2', 'moment of inertia of the pendulum about its mass centre',
                     0.0, 100.0, '(R1)'),
    'r_s': ParamSpec('m', 'distance from the swivel axis to the accelerometer',
                     0.0, 5.0, '(R2)', True),
    'release_angle': ParamSpec('rad', 'angle from the downward vertical the pendulum is '
                               'released from, at rest', 0.0, 3.0, '(R1)', True),
}
SPECS_USED = ('W', 'l_N', 'c_A', 'mu_theta')
ALL_SPECS: dict[str, ParamSpec] = {**RIG_SPECS, **{k: SPECS[k] for k in SPECS_USED}}

FRAME_ID = 'swivel_rig_pendulum'
# What an experimenter knows of the rig (c_A and mu_theta are what it measures).
GEOMETRY = ('m_P', 'l_P', 'I_P', 'r_s', 'release_angle', 'W', 'l_N')
H_MAX_DEFAULT = 2.5e-4     # largest Runge-Kutta step [s]; convergence is a test
NEWTON_ITERATIONS = 8      # event location: quadratic convergence, 3 or 4 are used

# Branches of (R1): sgn(phi_dot) = +1 or -1, or stuck (phi_dot = 0 for good).
MOVING_POS, MOVING_NEG, STUCK = 1, -1, 0


@dataclass(frozen=True)
class RigParams:
    """The rig's parameters (SI units), validated on construction.

    Defaults: a 0.5 kg pendulum, mass centre 150 mm below the axis, 5e-4 kg m^2 about its
    mass centre (a bar and a bob), accelerometer 50 mm from the axis (well inside the
    centre of percussion J / (m_P l_P) = 157 mm, where the tangential reading would
    vanish), released at 0.35 rad (20 deg), under the wheel load of Table III; c_A and
    mu_theta of Table III, l_N as the caster model decides (docs/model.md).
    """

    m_P: float = 0.5
    l_P: float = 0.15
    I_P: float = 5.0e-4
    r_s: float = 0.05
    release_angle: float = 0.35
    W: float = 57.7
    l_N: float = 0.015
    c_A: float = 0.0139
    mu_theta: float = 0.00128

    def __post_init__(self) -> None:
        for name, spec in ALL_SPECS.items():
            object.__setattr__(self, name, spec.check(name, getattr(self, name)))

    @property
    def J(self) -> float:
        """Moment of inertia about the swivel axis [kg m^2], (R1): I_P + m_P l_P^2."""
        return self.I_P + self.m_P * self.l_P ** 2

    @property
    def N_W(self) -> float:
        """Friction moment per unit mu_theta [N m]: W l_N, as in the caster model."""
        return self.W * self.l_N

    @property
    def M_C(self) -> float:
        """Coulomb friction moment of the bearing [N m], (R1): mu_theta W l_N."""
        return self.mu_theta * self.N_W

    @property
    def dead_band(self) -> float:
        """Largest |phi| [rad] where the pendulum can stick: m_P g l_P sin(phi) = M_C."""
        x = self.M_C / (self.m_P * GRAVITY_MPS2 * self.l_P)
        return math.asin(x) if x < 1.0 else math.pi / 2

    def replace(self, **changes) -> 'RigParams':
        """Return a validated copy with some values changed; unknown names are rejected."""
        unknown = sorted(set(changes) - set(ALL_SPECS))
        if unknown:
            raise ParameterError(f'unknown rig parameter(s) {", ".join(unknown)}; known: '
                                 f'{", ".join(ALL_SPECS)}')
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        """Return the parameters by name."""
        return {name: getattr(self, name) for name in ALL_SPECS}


def pack(p: RigParams) -> np.ndarray:
    """[1/J, m_P g l_P, c_A, M_C] for the compiled code."""
    return np.array([1.0 / p.J, p.m_P * GRAVITY_MPS2 * p.l_P, p.c_A, p.M_C])


@njit(cache=True, nogil=True)
def _accel(phi, om, mode, q):
    """phi_ddot on branch ``mode`` of (R1) [rad/s^2]."""
    if mode == STUCK:
        return 0.0
    return -(q[1] * math.sin(phi) + q[2] * om + mode * q[3]) * q[0]


@njit(cache=True, nogil=True)
def _rk4(phi, om, mode, h, q):
    """One classical Runge-Kutta step of (R1) on branch ``mode``: (phi, phi_dot)."""
    a1 = _accel(phi, om, mode, q)
    p2, o2 = phi + 0.5 * h * om, om + 0.5 * h * a1
    a2 = _accel(p2, o2, mode, q)
    p3, o3 = phi + 0.5 * h * o2, om + 0.5 * h * a2
    a3 = _accel(p3, o3, mode, q)
    p4, o4 = phi + h * o3, om + h * a3
    a4 = _accel(p4, o4, mode, q)
    return (phi + h * (om + 2.0 * o2 + 2.0 * o3 + o4) / 6.0,
            om + h * (a1 + 2.0 * a2 + 2.0 * a3 + a4) / 6.0)


@njit(cache=True, nogil=True)
def start_mode(phi, q):
    """Return the branch of a pendulum at rest at ``phi``.

    Stuck inside the friction band, else moving the way the gravity moment pulls it.
    """
    g = q[1] * math.sin(phi)
    if abs(g) <= q[3]:
        return STUCK
    return MOVING_NEG if g > 0.0 else MOVING_POS


@njit(cache=True, nogil=True)
def _step(phi, om, mode, h, q):
    """Advance by h, or up to the first zero of phi_dot inside it.

    Returns (phi, phi_dot, mode, tau): tau < h is the offset of the zero (an event: the
    new mode is the branch at rest there), tau = h a step without one.
    """
    p1, o1 = _rk4(phi, om, mode, h, q)
    if o1 * mode > 0.0:
        return p1, o1, mode, h
    # phi_dot reaches zero inside the step: Newton on the step length, from the secant
    # guess; d(phi_dot)/d(tau) is phi_ddot at the end of the partial step.
    tau = h * om / (om - o1) if om != o1 else h
    for _ in range(NEWTON_ITERATIONS):
        pe, oe = _rk4(phi, om, mode, tau, q)
        a = _accel(pe, oe, mode, q)
        if a == 0.0:
            break
        d = oe / a
        tau = min(max(tau - d, 0.0), h)
        if abs(d) <= 1e-15 * h:
            break
    pe, oe = _rk4(phi, om, mode, tau, q)
    return pe, 0.0, start_mode(pe, q), min(tau, h * (1.0 - 1e-15))


@njit(cache=True, nogil=True)
def integrate(phi, om, mode, t, t_out, h_max, q, out, events):
    """Integrate (R1) from time t to every time of ``t_out`` (increasing, >= t).

    ``out[k]`` = (phi, phi_dot, phi_ddot, mode) at t_out[k]; ``events`` gets the zeros of
    phi_dot (turning points and the final stop) as rows (t, phi, new mode) while it has
    room; returns (phi, phi_dot, mode, number of events).
    """
    ne = 0
    for k in range(t_out.shape[0]):
        span = t_out[k] - t
        if span > 0.0:
            n = max(1, int(math.ceil(span / h_max - 1e-9)))   # spans of any size
            h = span / n
            for i in range(n):
                left = h
                while mode != STUCK and left > 0.0:
                    phi, om, new, tau = _step(phi, om, mode, left, q)
                    if tau < left:           # a zero of phi_dot: reverse or stick
                        left -= tau
                        if ne < events.shape[0]:
                            events[ne, 0] = t + (i + 1) * h - left
                            events[ne, 1] = phi
                            events[ne, 2] = new
                        ne += 1
                        mode = new
                    else:
                        left = 0.0
            t = t_out[k]
        out[k, 0] = phi
        out[k, 1] = om
        out[k, 2] = _accel(phi, om, mode, q)
        out[k, 3] = mode
    return phi, om, mode, ne


def accelerometer(phi, phi_dot, phi_ddot, r_s: float) -> np.ndarray:
    """Specific force at the accelerometer in its frame, (n, 3) [m/s^2], eq. (R2)."""
    phi = np.asarray(phi, dtype=float)
    f = np.zeros(phi.shape + (3,))
    f[..., 0] = -r_s * np.asarray(phi_ddot) - GRAVITY_MPS2 * np.sin(phi)
    f[..., 2] = r_s * np.asarray(phi_dot) ** 2 + GRAVITY_MPS2 * np.cos(phi)
    return f


@dataclass
class RigTrajectory:
    """Samples of the rig.

    t [s], phi [rad], phi_dot [rad/s], phi_ddot [rad/s^2], accel (n, 3) [m/s^2] in the
    accelerometer frame, eq. (R2); moving: the pendulum swings (False while held or stuck).
    """

    t: np.ndarray
    phi: np.ndarray
    phi_dot: np.ndarray
    phi_ddot: np.ndarray
    accel: np.ndarray
    moving: np.ndarray

    def __len__(self) -> int:
        return len(self.t)


class RigSimulator:
    """The rig advanced sample by sample: held at the release angle until :meth:`release`.

    Used by the ROS node and by the identification's model fit. ``t_rest`` is the time
    the pendulum stopped for good (None while it swings or is held).
    """

    def __init__(self, params: RigParams, h_max: float = H_MAX_DEFAULT, t0: float = 0.0):
        self.h_max = ParamSpec('s', 'largest step', 0.0, 0.01, low_open=True).check(
            'h_max', h_max)
        self.params = params
        self.t = float(t0)
        self.held = True
        self.phi = params.release_angle
        self.phi_dot = 0.0
        self.mode = STUCK
        self.t_release: float | None = None
        self.t_rest: float | None = None
        self.turns = 0           # zeros of phi_dot while swinging (the last is the stop)

    @property
    def params(self) -> RigParams:
        """Return the parameters in use."""
        return self._params

    @params.setter
    def params(self, params: RigParams) -> None:
        """Set new parameters; they act from the current time on.

        A held pendulum moves to the new release angle.
        """
        self._params = params
        self._q = pack(params)
        if getattr(self, 'held', False):
            self.phi = params.release_angle

    def release(self, t: float | None = None) -> None:
        """Lift the pendulum to release_angle, at rest, and let it go at time t (now)."""
        self.t = self.t if t is None else float(t)
        self.held = False
        self.phi, self.phi_dot = self.params.release_angle, 0.0
        self.mode = int(start_mode(self.phi, self._q))
        self.t_release = self.t
        self.t_rest = self.t if self.mode == STUCK else None
        self.turns = 0

    def advance(self, t_out) -> RigTrajectory:
        """Advance to the times ``t_out`` (increasing, after now); return the samples."""
        t_out = np.ascontiguousarray(t_out, dtype=np.float64)
        n = t_out.size
        if n and (t_out[0] < self.t - 1e-12 or np.any(np.diff(t_out) <= 0.0)):
            raise ParameterError(f'sample times must increase from t={self.t:.6f} s')
        out = np.empty((n, 4))
        if self.held:
            out[:] = (self.phi, 0.0, 0.0, STUCK)
        else:
            # room for far more zeros of phi_dot than samples (two per step at most)
            events = np.empty((4 * n + 16, 3))
            phi, om, mode, ne = integrate(self.phi, self.phi_dot, self.mode, self.t, t_out,
                                          self.h_max, self._q, out, events)
            self.turns += ne
            if mode == STUCK and self.t_rest is None and ne:
                self.t_rest = float(events[min(ne, events.shape[0]) - 1, 0])
            self.phi, self.phi_dot, self.mode = float(phi), float(om), int(mode)
        if n:
            self.t = float(t_out[-1])
        return RigTrajectory(t_out, out[:, 0].copy(), out[:, 1].copy(), out[:, 2].copy(),
                             accelerometer(out[:, 0], out[:, 1], out[:, 2],
                                           self.params.r_s),
                             out[:, 3] != STUCK)


def simulate_rig(params: RigParams, duration: float, dt_out: float = 1.0e-3,
                 t_release: float = 0.0, h_max: float = H_MAX_DEFAULT) -> RigTrajectory:
    """Simulate a free swing: held until ``t_release``, then released.

    Samples at dt_out, 2 dt_out, ... up to ``duration`` [s].
    """
    duration = ParamSpec('s', 'duration', 0.0, 1.0e5, low_open=True).check('duration',
                                                                           duration)
    dt_out = ParamSpec('s', 'output interval', 0.0, 1.0, low_open=True).check('dt_out',
                                                                              dt_out)
    t = dt_out * np.arange(1, int(math.floor(duration / dt_out + 1e-9)) + 1)
    sim = RigSimulator(params, h_max=h_max)
    before = t <= t_release
    parts = [sim.advance(t[before])]
    sim.release(t_release)
    parts.append(sim.advance(t[~before]))
    return RigTrajectory(*(np.concatenate([getattr(p, f.name) for p in parts])
                           for f in dataclasses.fields(RigTrajectory)))
