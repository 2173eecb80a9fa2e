"""Limit cycles of the caster: periodic shimmy found by shooting on a Poincare section.

Persistence is decided by the cycle itself, not by a time window: a shimmy persists at a
speed when the model has a periodic orbit there that attracts its neighbours (a stable
limit cycle). The orbit is found on the Poincare section

    S = {y_A = 0, y_A_dot > 0}    (the upward zero crossing of the fork deflection, eq. (4))

with section coordinates x = (theta, y_A_dot, theta_dot). One return to S is a flight of
the integrator (:class:`caster_sim.physics.simulate.Simulator`); the crossing is located
on its dense output (samples every ``DT_FLIGHT``, which come from the collocation
polynomial of the step that holds them) by cubic Hermite interpolation with the state's
own derivatives.

1. **Transient.** From a developed shimmy (:func:`developed_shimmy`: a fork deflection
   whose spring force is ``START_FORK_FORCE`` F_Cmax, 7.3 mm at Table III's values, above
   the 1 to 3 mm of every cycle of the seven cases and in the basin of the largest one,
   its velocity capped so that the start's slip angle atan(y_A_dot / v) is at most
   ``START_SLIP_RAD``: a shimmy about straight running, not a caster thrown sideways)
   the model is integrated period after period, a damped fixed-point iteration of the
   return map P.
2. **Newton.** Once successive section points change by less than ``SETTLED`` (of the
   orbit's range), Newton's method solves P(x) = x with the Jacobian DP by central finite
   differences (3 coordinates, 6 flights). The rolling/sliding switches of eq. (3) are
   located as events by the integrator, and the regularised signs are smooth, so the
   return map is piecewise smooth and smooth near a cycle whose switches are transversal:
   finite differences of size ``FD_REL`` of the orbit's range are far above the flight's
   numerical noise and far below its nonlinearity.
3. **Floquet stability.** The multipliers are the eigenvalues of DP at the fixed point
   (the trivial multiplier 1, along the flow, is removed by the section): ``floquet_max``
   is the largest magnitude, < 1 for a stable cycle. Why the Jacobian and not the
   contraction rate of the transient: the rate gives only the magnitude of the slowest
   mode and is swamped by the faster ones when they decay similarly; the Jacobian gives
   all three multipliers, also for an unstable cycle. (The observed contraction of the
   transient agrees with floquet_max where one real multiplier dominates: 0.883 against
   0.882 for case 7 at 7 m/s.)
4. **No cycle.** The transient decays to straight running: the amplitude of the lateral
   acceleration at A over the last ``WINDOW_S`` falls below ``REST_MPS2`` (1 % of the
   detector's threshold). That is decided by the envelope whenever it happens, not at a
   fixed time; a run still undecided after ``T_MAX_S`` of simulated time is reported as
   such. That happens just below a fold (where the stable and the unstable cycle meet):
   the transient passes the ghost of the cycle with a nearly constant drift, for minutes,
   Newton finds no fixed point, and no stable cycle has been shown there. A run that
   after ``T_MAX_S`` neither decayed nor settled (section points still moving by more
   than ``SETTLED`` in the second half of the run, in bursts too) is IRREGULAR: a
   persistent shimmy that is not periodic (case 1 at 7 m/s: 91 m/s^2 with a frequency
   wandering between 22 and 23.4 Hz). With strong swivel friction (l_N = 1 m) the flights
   still carry numerical noise of 1e-5 to 1e-4 of the orbit's range at H_MAX_CYCLE, and a
   cycle blurred by it can be UNDECIDED too (case 1 at 1.7 m/s).
5. **Departed.** An orbit that leaves the neighbourhood of straight running, |theta| >
   ``NEAR_RAD`` for a whole ``CHUNK_S`` of the transient, or anywhere on the orbit a
   verdict would rest on (the stable cycle's period, the last second of an irregular
   run), is DEPARTED: no shimmy about straight running persists there. At low speeds a
   start too violent for the speed swings the caster out towards theta = -pi/2, where
   cos(beta) ~ 0 and the sliding cornering force has no restoring moment in this model;
   the paper's model and experiment describe small oscillations about straight running
   (the cycles of cases 1, 4 and 7 stay within |theta| < 0.07 rad).
6. **The hit's fate.** From the state right after the pendulum's hit on straight running
   (:func:`after_hit`) the same transient tells whether the hit ends on a persistent
   shimmy or decays, whenever that happens: where straight running survives the hit in
   the long run although its vibration outlasts the ten-second window, the paper's
   criterion counted a slow decay.
7. **Unstable cycle.** In a bistable band (a stable cycle and stable straight running)
   the basin boundary of straight running is an unstable cycle. It is found by bisecting
   the scale s of the stable cycle's section point between decay and growth, then Newton
   from the section point where the bisected trajectory lingers (:func:`unstable_cycle`).

The amplitude is measured as the detector measures it (half the peak-to-peak lateral
acceleration at A, ``Trajectory.a_lateral``), here over one period sampled every
``DT_AMPLITUDE``; the frequency is 1 / period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .inputs import HalfSinePulse
from .shimmy import _window_amplitude, amplitude, dominant_frequency
from .params import CasterParams, ParameterError, check_speed
from .simulate import SimulationDiverged, Simulator, Trajectory, simulate
from .stability import eigenvalues

STABLE, UNSTABLE, NONE, IRREGULAR, UNDECIDED, DEPARTED = (
    'stable', 'unstable', 'none', 'irregular', 'undecided', 'departed')
PERSISTENT = (STABLE, IRREGULAR)   # the kinds where a shimmy persists
NOT_PERSISTENT = (NONE, DEPARTED)  # the kinds where no shimmy about straight running does

DT_FLIGHT = 1.0e-4      # output interval of the flights [s]
DT_AMPLITUDE = 2.0e-5   # output interval of the period the amplitude is measured on [s]
START_FORK_FORCE = 12.0  # fork force K_Ay y_A of the start, in units of F_Cmax
# Largest slip angle atan(y_A_dot / v) of the start [rad]: it keeps a low-speed start
# (case 1 at 0.1 m/s: y_A_dot = 1.03 m/s, 84 deg) about straight running.
START_SLIP_RAD = 0.5
NEAR_RAD = 0.5          # |theta| bound of the neighbourhood of straight running [rad]
REST_MPS2 = 0.01        # lateral amplitude below which the caster runs straight [m/s^2]
WINDOW_S = 0.2          # window of that amplitude (the detector's) [s]
CHUNK_S = 1.0           # simulated time per transient call [s]
T_MAX_S = 300.0         # simulated time after which a transient is undecided [s]
SETTLED = 1.0e-3        # section-point change (of the orbit's range) that starts Newton
FD_REL = 1.0e-3         # finite-difference step, of the orbit's range per coordinate
RESIDUAL_TOL = 1.0e-8   # converged residual P(x) - x, of the orbit's range
STEP_TOL = 1.0e-6       # converged Newton step, of the orbit's range
NEWTON_MAXITER = 8
# Largest internal step of the flights [s]. Newton needs a return map that is smooth far
# below FD_REL: restarting the integrator on the section moved the next section point by
# up to 5e-3 of the orbit's range at h_max = 2 ms with strong swivel friction (l_N = 1 m,
# case 1 at 2 m/s), and by less than 1e-7 at 0.25 ms.
H_MAX_CYCLE = 2.5e-4
BISECTIONS = 14         # bisections of the start scale for the unstable cycle
LINGER_AWAY = 0.1       # distance from the stable cycle (of its size) of a lingering point


@dataclass(frozen=True)
class LimitCycle:
    """What the shooting found at one speed (SI units).

    kind: STABLE, UNSTABLE (a periodic orbit with a multiplier outside the unit circle),
    NONE (the developed shimmy decays to straight running), IRREGULAR (after T_MAX_S it
    has neither decayed nor settled on a periodic orbit: a bounded oscillation whose
    section points still move by more than SETTLED in the second half of the run;
    amplitude and mean frequency of its
    last second are given), UNDECIDED (it settled but Newton found no fixed point: the
    ghost of a cycle just below a fold). amplitude_mps2: half peak-to-peak lateral
    acceleration at A over one period; frequency_hz = 1 / period_s; floquet_max: largest
    multiplier magnitude of the return map; multipliers: all three; z_section: [y_A,
    theta, y_A_dot, theta_dot] on the section; decay_time_s: for NONE, the simulated time
    until the envelope fell below REST_MPS2; simulated_s: all simulated time spent;
    z_start: the state the search started from; theta_max_rad: largest |theta| of the
    orbit the verdict rests on (DEPARTED: of the chunk or orbit that left).
    DEPARTED: the orbit left |theta| <= NEAR_RAD (module doc).
    """

    kind: str
    speed_mps: float
    amplitude_mps2: float | None = None
    frequency_hz: float | None = None
    period_s: float | None = None
    floquet_max: float | None = None
    multipliers: tuple = ()
    z_section: tuple | None = None
    decay_time_s: float | None = None
    simulated_s: float = 0.0
    z_start: tuple | None = None
    theta_max_rad: float | None = None


@dataclass
class _Counter:
    simulated_s: float = 0.0    # simulated time spent by one search [s]


def developed_shimmy(params: CasterParams, speed: float) -> np.ndarray:
    """Return a developed shimmy on the section, [y_A, theta, y_A_dot, theta_dot].

    A swings through y_A = 0, the caster straight, with the velocity of a fork deflection
    whose spring force is START_FORK_FORCE times F_Cmax (eq. (3), (4)), at the frequency of
    the least damped linear mode (stability.eigenvalues), at most speed tan(START_SLIP_RAD):
    with theta = theta_dot = 0 the contact moves sideways at y_A_dot, so that is a start
    slip angle (eq. (2)) of at most START_SLIP_RAD.
    """
    lam = eigenvalues(params, [speed])[0]
    omega = max(float(np.abs(lam.imag).max()), 2.0 * math.pi)
    y_A_dot = min(START_FORK_FORCE * params.F_Cmax / params.K_Ay * omega,
                  speed * math.tan(START_SLIP_RAD))
    return np.array([0.0, 0.0, y_A_dot, 0.0])


def after_hit(params: CasterParams, speed: float, peak: float = 20.0,
              duration: float = 0.010, h_max: float = H_MAX_CYCLE) -> np.ndarray:
    """Return the state [y_A, theta, y_A_dot, theta_dot] right after the pendulum's hit.

    The hit is a half-sine lateral force of ``peak`` [N] for ``duration`` [s] at A, from
    straight running at ``speed`` [m/s]: the start from which :func:`find_cycle` tells the
    hit's fate (a persistent shimmy or straight running again); steps of at most ``h_max``.
    """
    tr = simulate(params, speed, duration, pulses=[HalfSinePulse(t_start=0.0, peak=peak,
                                                                 duration=duration)],
                  dt_out=duration / 100.0, h_max=min(h_max, duration / 10.0))
    return np.array([tr.y_A[-1], tr.theta[-1], tr.y_A_dot[-1], tr.theta_dot[-1]])


def _derivatives(tr: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    z = np.column_stack([tr.y_A, tr.theta, tr.y_A_dot, tr.theta_dot])
    dz = np.column_stack([tr.y_A_dot, tr.theta_dot, tr.y_A_ddot, tr.theta_ddot])
    return z, dz


def _hermite(t0, z0, d0, t1, z1, d1, tc):
    """Cubic Hermite interpolation of every column at tc in [t0, t1]."""
    h = t1 - t0
    s = (tc - t0) / h
    h00 = 2 * s ** 3 - 3 * s ** 2 + 1
    h10 = s ** 3 - 2 * s ** 2 + s
    h01 = -2 * s ** 3 + 3 * s ** 2
    h11 = s ** 3 - s ** 2
    return h00 * z0 + h10 * h * d0 + h01 * z1 + h11 * h * d1


def _crossings(t, z, dz, t_prev, z_prev, dz_prev):
    """Return (time, state) of every upward zero crossing of y_A in the samples.

    The previous sample (t_prev, z_prev, dz_prev) is prepended to the samples.
    """
    t = np.concatenate([[t_prev], t])
    z = np.vstack([z_prev, z])
    dz = np.vstack([dz_prev, dz])
    i = np.nonzero((z[:-1, 0] < 0.0) & (z[1:, 0] >= 0.0))[0]
    if not i.size:
        return []
    t0, t1 = t[i], t[i + 1]
    z0, z1, d0, d1 = z[i], z[i + 1], dz[i], dz[i + 1]
    # Newton on the Hermite cubic of y_A (its slope: the Hermite cubic of y_A_dot, close
    # enough for the iteration), from the secant root, kept inside the interval.
    tc = t0 - z0[:, 0] * (t1 - t0) / (z1[:, 0] - z0[:, 0])
    for _ in range(6):
        y = _hermite(t0, z0[:, 0], d0[:, 0], t1, z1[:, 0], d1[:, 0], tc)
        v = _hermite(t0, z0[:, 2], d0[:, 2], t1, z1[:, 2], d1[:, 2], tc)
        tc = np.clip(tc - y / np.where(v > 0.0, v, np.inf), t0, t1)
    zc = _hermite(t0[:, None], z0, d0, t1[:, None], z1, d1, tc[:, None])
    zc[:, 0] = 0.0
    return list(zip(tc, zc))


def _flight(params, speed, z, h_max, counter, period_guess, dt_out=DT_FLIGHT):
    """One return to the section from the section point z: (period, state, trajectory)."""
    z = np.asarray(z, dtype=float)
    sim = Simulator(params, dt_out=dt_out, h_max=h_max, z0=z)
    n = max(16, int(math.ceil(1.5 * period_guess / dt_out)))
    parts, last = [], (0.0, z, _rate(params, speed, z))
    while sim.t < 20.0 * period_guess + 1.0:
        tr = sim.advance(n, speed)
        counter.simulated_s += n * dt_out
        parts.append(tr)
        zz, dd = _derivatives(tr)
        hits = _crossings(tr.t, zz, dd, *last)
        if hits:
            tc, zc = hits[0]
            return tc, zc, Trajectory.concatenate(parts)
        last = (tr.t[-1], zz[-1], dd[-1])
    return None


def _rate(params, speed, z):
    """dz/dt at z (no disturbance): one zero-length evaluation of the model."""
    from .model import N_OUT, outputs, pack
    out = np.empty(N_OUT)
    outputs(np.asarray(z, dtype=float), float(speed), 0.0, 0.0, pack(params), out)
    return np.array([z[2], z[3], out[0], out[1]])


def _scale(tr: Trajectory) -> np.ndarray:
    """Range of the section coordinates (theta, y_A_dot, theta_dot) over an orbit."""
    return np.array([np.ptp(tr.theta), np.ptp(tr.y_A_dot), np.ptp(tr.theta_dot)]) + 1e-12


def _full(x):
    return np.array([0.0, x[0], x[1], x[2]])


def _newton(params, speed, z, h_max, counter):
    """Find the fixed point of the return map from section point z: (z*, DP, period) or None.

    Converged when the Newton step is below STEP_TOL of the orbit's range in every
    coordinate, or the residual P(x) - x below RESIDUAL_TOL (the flights' own noise is
    about 1e-8 of it; a multiplier near 1 makes the step far larger than the residual).
    """
    x = np.asarray(z, dtype=float)[1:]
    period = 0.05
    for _ in range(NEWTON_MAXITER):
        base = _flight(params, speed, _full(x), h_max, counter, period)
        if base is None:
            return None
        period, zp, orbit = base
        scale = _scale(orbit)
        J = np.empty((3, 3))
        for j in range(3):
            d = FD_REL * scale[j]
            ends = []
            for sign in (1.0, -1.0):
                xe = x.copy()
                xe[j] += sign * d
                f = _flight(params, speed, _full(xe), h_max, counter, period)
                if f is None:
                    return None
                ends.append(f[1][1:])
            J[:, j] = (ends[0] - ends[1]) / (2.0 * d)
        g = zp[1:] - x
        if np.max(np.abs(g) / scale) < RESIDUAL_TOL:
            return _full(x), J, period
        try:
            step = np.linalg.solve(J - np.eye(3), -g)
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(step)) or np.max(np.abs(step) / scale) > 0.5:
            return None   # far from a fixed point: Newton is not to be trusted here
        x = x + step
        if np.max(np.abs(step) / scale) < STEP_TOL:
            return _full(x), J, period
    return None


def _measure(params, speed, z, J, h_max, counter, kind, **extra) -> LimitCycle:
    """Measure the cycle through section point z: amplitude and frequency over one fine period."""
    f = _flight(params, speed, z, h_max, counter, 0.05, dt_out=DT_AMPLITUDE)
    period, _, orbit = f
    one = orbit.t <= period
    mult = np.linalg.eigvals(J)
    mult = mult[np.argsort(-np.abs(mult))]
    theta_max = float(np.abs(orbit.theta[one]).max())
    if theta_max > NEAR_RAD:
        kind = DEPARTED
    return LimitCycle(kind=kind, speed_mps=float(speed), theta_max_rad=theta_max,
                      amplitude_mps2=0.5 * float(np.ptp(orbit.a_lateral[one])),
                      frequency_hz=float(1.0 / period), period_s=float(period),
                      floquet_max=float(np.abs(mult[0])),
                      multipliers=tuple(complex(m) for m in mult),
                      z_section=tuple(float(v) for v in z),
                      simulated_s=counter.simulated_s, **extra)


def _transient(params, speed, z0, h_max, counter, t_max=T_MAX_S):
    """Integrate from z0 period after period until the shimmy dies or settles.

    Yields (verdict, info): 'settled' (info: the last section point ``z``, every section
    point so far ``points``) each time successive
    section points have come ten times closer, then NONE (info: ``decay_time_s``),
    DEPARTED (info: ``theta_max``: a whole chunk beyond NEAR_RAD) or UNDECIDED and stops.
    """
    z0 = np.asarray(z0, dtype=float)
    sim = Simulator(params, dt_out=DT_FLIGHT, h_max=h_max, z0=z0)
    n = int(round(CHUNK_S / DT_FLIGHT))
    nw = int(round(WINDOW_S / DT_FLIGHT))
    points, last, gate = [], (0.0, z0, _rate(params, speed, z0)), SETTLED
    while sim.t < t_max - 1e-9:
        tr = sim.advance(n, speed)
        counter.simulated_s += CHUNK_S
        zz, dd = _derivatives(tr)
        points += [zc for _, zc in _crossings(tr.t, zz, dd, *last)]
        last = (tr.t[-1], zz[-1], dd[-1])
        if np.abs(tr.theta).min() > NEAR_RAD:
            yield DEPARTED, {'theta_max': float(np.abs(tr.theta).max()), 'points': points}
            return
        a = tr.a_lateral
        if 0.5 * np.ptp(a[-nw:]) < REST_MPS2:
            # The first sample from which the envelope stays below the rest level.
            above = np.nonzero(_window_amplitude(a, nw) >= REST_MPS2)[0]
            t_rest = float(tr.t[min(above[-1] + 1, a.size - 1)]) if above.size else \
                float(tr.t[0])
            yield NONE, {'decay_time_s': t_rest, 'points': points}
            return
        if len(points) >= 3:
            step = np.max(np.abs(points[-1][1:] - points[-2][1:]) / _scale(tr))
            if step < gate:
                yield 'settled', {'z': points[-1], 'points': points}
                gate = step * 0.1
    # Irregular: some steps of the second half of the run are large (a bounded oscillation
    # that keeps moving, in bursts too); a ghost drifts by tiny steps only.
    tail = np.asarray(points[len(points) // 2:])
    steps = np.max(np.abs(np.diff(tail[:, 1:], axis=0)) / _scale(tr), axis=1) \
        if len(tail) >= 2 else np.zeros(1)
    yield UNDECIDED, {'points': points, 'moving': bool(steps.max() > SETTLED), 'traj': tr}


def find_cycle(params: CasterParams, speed: float, z0=None, h_max: float = H_MAX_CYCLE,
               t_max: float = T_MAX_S) -> LimitCycle:
    """Is there a stable limit cycle at ``speed`` [m/s]? Shooting from a developed shimmy.

    ``z0``: start state (default :func:`developed_shimmy`); it should lie above any
    unstable cycle, in the basin of the stable one if there is one. See the module doc.
    """
    speed = check_speed(speed)
    z0 = developed_shimmy(params, speed) if z0 is None else np.asarray(z0, dtype=float)
    start = tuple(float(v) for v in z0)
    counter = _Counter()
    try:
        for verdict, info in _transient(params, speed, z0, h_max, counter, t_max):
            if verdict == NONE:
                return LimitCycle(NONE, speed, decay_time_s=info['decay_time_s'],
                                  simulated_s=counter.simulated_s, z_start=start)
            if verdict == DEPARTED:
                return LimitCycle(DEPARTED, speed, simulated_s=counter.simulated_s,
                                  z_start=start, theta_max_rad=info['theta_max'])
            if verdict == UNDECIDED:
                return _undecided(speed, info, counter, start)
            found = _newton(params, speed, info['z'], h_max, counter)
            if found is None:
                continue
            z, J, _ = found
            if np.max(np.abs(np.linalg.eigvals(J))) < 1.0:
                return _measure(params, speed, z, J, h_max, counter, STABLE, z_start=start)
    except SimulationDiverged as exc:
        raise ParameterError(f'speed={speed:g} m/s: the integration failed ({exc})') from None
    return LimitCycle(UNDECIDED, speed, simulated_s=counter.simulated_s, z_start=start)


def _undecided(speed, info, counter, start) -> LimitCycle:
    """Classify a transient that settled on nothing: IRREGULAR, DEPARTED or UNDECIDED.

    IRREGULAR comes with the last second's amplitude and mean frequency; DEPARTED means that
    second leaves |theta| <= NEAR_RAD.
    """
    tr = info['traj']
    theta_max = float(np.abs(tr.theta).max())
    if theta_max > NEAR_RAD:
        return LimitCycle(DEPARTED, speed, simulated_s=counter.simulated_s, z_start=start,
                          theta_max_rad=theta_max)
    if not info['moving']:
        return LimitCycle(UNDECIDED, speed, simulated_s=counter.simulated_s, z_start=start,
                          theta_max_rad=theta_max)
    f = dominant_frequency(tr.t, tr.a_lateral)
    return LimitCycle(IRREGULAR, speed, amplitude_mps2=amplitude(tr.a_lateral),
                      frequency_hz=None if math.isnan(f) else f,
                      simulated_s=counter.simulated_s, z_start=start, theta_max_rad=theta_max)


def _fate(params, speed, z0, h_max, counter, stable: LimitCycle):
    """Tell the fate of the trajectory from z0, with its section points.

    True: it reaches the stable cycle, False: it decays, None: undecided.
    """
    zs = np.asarray(stable.z_section)
    for verdict, info in _transient(params, speed, z0, h_max, counter, T_MAX_S):
        if verdict == NONE:
            return False, info['points']
        if verdict in (UNDECIDED, DEPARTED):
            return None, info['points']
        if np.max(np.abs(info['z'] - zs)) < 0.01 * np.max(np.abs(zs)):
            return True, info['points']
    return None, []


def unstable_cycle(params: CasterParams, stable: LimitCycle,
                   h_max: float = H_MAX_CYCLE) -> LimitCycle | None:
    """Find the unstable cycle between straight running and the stable cycle, or None.

    Bisection of the scale s of the stable cycle's section point (start s z*) between a
    start that decays and one that reaches the stable cycle. The last growing start
    lingers near the saddle cycle, which is the basin boundary of straight running; Newton
    from the section point of that trajectory that moved least, away from the stable cycle
    (farther than LINGER_AWAY of its size), finds it.
    """
    if stable.kind != STABLE:
        return None
    speed = stable.speed_mps
    counter = _Counter()
    zs = np.asarray(stable.z_section)
    lo, hi, near = 0.0, 1.0, []
    for _ in range(BISECTIONS):
        mid = 0.5 * (lo + hi)
        grows, points = _fate(params, speed, mid * zs, h_max, counter, stable)
        if grows is None:
            return None
        if grows:
            hi, near = mid, points
        else:
            lo = mid
        if hi < 1e-3:
            return None   # every start but zero grows: no basin of straight running
    if lo == 0.0 or len(near) < 2:
        return None
    # Where the trajectory lingers before it reaches the stable cycle: the points near
    # the stable cycle move least of all, and Newton from them finds the stable one.
    far = [i for i in range(len(near) - 1)
           if np.max(np.abs(near[i] - zs)) > LINGER_AWAY * np.max(np.abs(zs))]
    if not far:
        return None
    steps = [np.max(np.abs(near[i + 1] - near[i])) for i in far]
    found = _newton(params, speed, near[far[int(np.argmin(steps))]], h_max, counter)
    if found is None:
        return None
    z, J, _ = found
    if np.max(np.abs(np.linalg.eigvals(J))) <= 1.0:
        return None
    return _measure(params, speed, z, J, h_max, counter, UNSTABLE)
