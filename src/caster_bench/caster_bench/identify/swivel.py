"""c_A and mu_theta from a free swing of the swivel pendulum rig (Ioi et al., Sec. IV-A).

Two methods on the same record (the accelerometer only, as on the paper's rig; the model
is eqs. (R1), (R2) of docs/model.md, :mod:`caster_sim.physics.swivel_rig`):

* :func:`paper_method`: the paper's. The pendulum's angular acceleration and velocity
  come from the tangential acceleration, integrated in time (the gravity component of the
  reading is removed with the integrated angle); on the samples near the vertical, where
  the gravity moment is small, J phi_ddot = -c_A phi_dot - mu_theta N_W sgn(phi_dot) is
  solved by linear least squares for c_A and mu_theta (the gravity moment neglected).
* :func:`free_decay_fit`: the whole free decay, both accelerometer axes, fitted with the
  rig model (nonlinear least squares over c_A, mu_theta, the release angle and the
  release time). Viscous damping shapes the early, large swings (a decay proportional to
  the amplitude), Coulomb friction the late ones (a constant loss per swing, and where the
  pendulum sticks), so the two are told apart by the whole record, not by a window.

Confidence intervals are 1.96 standard errors from the least-squares covariance with
the residual variance of the fit (white measurement noise assumed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from caster_sim.physics.params import GRAVITY_MPS2
from caster_sim.physics.swivel_rig import RigParams, RigSimulator

from .records import RecordError, Swing

Z95 = 1.959963984540054
NEAR_VERTICAL_RAD = 0.02     # window of the paper's method: |phi| below it
CORRELATION_LIMIT = 0.98     # |correlation| of the two estimates beyond which they blur
RELATIVE_CI_LIMIT = 0.5      # half-width of an interval beyond which it says little
MIN_TURNS = 3
TAIL_AFTER_REST_S = 1.0      # rest samples kept after the pendulum stopped [s]
HEAD = 50                    # samples that give the held level and the noise
DEPART_SIGMA = 5.0           # a release departs by more noise std than this
LAG_MARGIN = 20              # samples before a noisy release's CUSUM start, not fitted
HELD_S = 2.0                 # held stretch before the release in the fit [s]
RESTARTS = ((1.03, 0.85), (0.97, 1.15))   # (c_A, mu_theta) factors of the restarts
FIRST_WINDOW_S = 1.0         # first window of the free-decay fit's continuation [s]


@dataclass
class Estimate:
    """One method's result: values, 95 % intervals, residual, what it used, warnings."""

    method: str
    c_A: float
    mu_theta: float
    c_A_ci95: tuple[float, float]
    mu_theta_ci95: tuple[float, float]
    samples_used: int
    residual_rms: float
    correlation: float
    warnings: list[str] = field(default_factory=list)
    extra: dict = field(default_factory=dict)
    covariance: np.ndarray | None = None   # of (c_A, mu_theta), the intervals' variances

    def covariance_json(self) -> dict | None:
        """Return the covariance of (c_A, mu_theta) as JSON, or None where it is not finite.

        ``{'names': ['c_A', 'mu_theta'], 'space': 'linear', 'matrix': [[...], [...]]}``;
        its diagonal is the squared standard errors the 95 % intervals are made of
        (interval = value +- 1.96 sd). ``design --uncertain-from`` reads it.
        """
        c = self.covariance
        if c is None or not np.all(np.isfinite(c)):
            return None
        return {'names': ['c_A', 'mu_theta'], 'space': 'linear',
                'matrix': [[float(c[0, 0]), float(c[0, 1])], [float(c[1, 0]), float(c[1, 1])]]}

    def as_dict(self) -> dict:
        """JSON-ready: a value that could not be estimated is None."""
        def num(x):
            return float(x) if math.isfinite(x) else None
        d = {'method': self.method, 'c_A': num(self.c_A), 'mu_theta': num(self.mu_theta),
             'c_A_ci95': [num(x) for x in self.c_A_ci95],
             'mu_theta_ci95': [num(x) for x in self.mu_theta_ci95],
             'samples_used': self.samples_used, 'residual_rms': num(self.residual_rms),
             'correlation': num(self.correlation), 'covariance': self.covariance_json(),
             'warnings': list(self.warnings)}
        d.update(self.extra)
        return d


@dataclass
class Release:
    """Where the swing starts and ends.

    The index of the first moving sample, the angle held before (from the gravity
    components of the reading), the noise of the held reading, and the index after the
    last sample that differs from the final reading (the end of motion).
    """

    index: int
    phi0: float
    noise: float
    end: int
    lag: int = 0     # samples before ``index`` that may already be released (noise)


def find_release(swing: Swing, rig: RigParams) -> Release:
    """Find the first sample that departs from the held reading for good (or RecordError).

    The held level and the noise of each axis come from the first ``HEAD`` samples
    (median; median absolute difference); a departure is more than ``DEPART_SIGMA`` noise
    standard deviations on either axis, sustained: the mean departure of the next
    ``HEAD`` samples is more than twice the noise too (an isolated spike is not a release).
    """
    f = swing.accel[:, [0, 2]]
    head = f[:HEAD]
    level = np.median(head, axis=0)
    noise = np.median(np.abs(np.diff(head, axis=0)), axis=0) / 0.6745 / math.sqrt(2.0)
    limit = np.maximum(DEPART_SIGMA * noise, 1e-6)
    dev = np.abs(f - level)
    out = (dev > limit).any(axis=1)
    run = np.convolve(dev.max(axis=1), np.ones(HEAD) / HEAD, mode='full')[HEAD - 1:]
    moved = np.nonzero(out & (run > 2.0 * noise.max() + 1e-7))[0]
    if not moved.size:
        raise RecordError(f'{swing.source}: no swing in the record: the accelerometer '
                          f'reading never leaves its first value by more than '
                          f'{limit.max():.3g} m/s^2')
    i = int(moved[0])
    if swing.t.size - i < 200:
        raise RecordError(f'{swing.source}: the swing has {swing.t.size - i} samples after '
                          'the release, too short (at least 200)')
    last = np.abs(f - f[-HEAD:].mean(axis=0)).max(axis=1) > limit.max()
    end = int(np.nonzero(last)[0][-1]) + 1 if last.any() else f.shape[0]
    # In noise the departure shows some samples after the release: a CUSUM of the
    # tangential departure (its sign after the release) goes back to where it began. The
    # samples from there on are neither held nor fitted, and the release time is free
    # over them.
    lag = 0
    if noise.max() > 0.0:
        d = np.sign(np.mean(f[i:i + HEAD, 0] - level[0])) * (f[:i + 1, 0] - level[0])
        g, began = 0.0, 0
        for k, x in enumerate(d.tolist()):
            g = max(0.0, g + x - 0.5 * noise[0])
            if g == 0.0:
                began = k
        lag = min(i - began + LAG_MARGIN, max(i - 1, 0))
    held = f[:max(i - lag, 1)]
    phi0 = float(math.atan2(-held[:, 0].mean(), held[:, 1].mean())) if i > 0 \
        else rig.release_angle
    return Release(i, phi0, float(noise.max()), max(end, i + 200), lag)


def _interval(x: float, sd: float) -> tuple[float, float]:
    return (x - Z95 * sd, x + Z95 * sd)


def _judge(est: Estimate, turns: int) -> None:
    """Warnings when the record cannot tell c_A and mu_theta apart."""
    if turns < MIN_TURNS:
        est.warnings.append(f'only {turns} swing reversals: too few to separate c_A and '
                            'mu_theta')
    if abs(est.correlation) > CORRELATION_LIMIT:
        est.warnings.append(f'c_A and mu_theta correlate at {est.correlation:+.3f}: the '
                            'data cannot separate viscous and Coulomb friction')
    for name, x, (lo, hi) in (('c_A', est.c_A, est.c_A_ci95),
                              ('mu_theta', est.mu_theta, est.mu_theta_ci95)):
        if not (x > 0 and (hi - lo) / 2 <= RELATIVE_CI_LIMIT * x):
            est.warnings.append(f'{name} = {x:.4g} with 95 % interval [{lo:.4g}, {hi:.4g}]: '
                                'too much noise for this record')


def integrate_swing(swing: Swing, rig: RigParams, rel: Release):
    """Integrate the tangential reading (the paper's step 1): (t, phi, phi_dot, phi_ddot).

    phi_ddot = -(f_x(t) + g sin(phi)) / r_s (eq. (R2) solved for it) is integrated from rest
    at the held angle, to the end of motion, with classical Runge-Kutta steps on the
    record's own time steps (f_x between samples from a cubic spline): the gravity term
    feeds the integrated angle back, so a second-order scheme would drift visibly.
    """
    from scipy.interpolate import CubicSpline
    first = max(rel.index - 1, 0)
    t = swing.t[first:rel.end]
    f = swing.accel[first:rel.end, 0].copy()
    # Released at the last held sample: the reading jumps there, so its released value
    # is extrapolated from the next three samples (a held value would smear the jump of
    # phi_ddot over the first step and start the velocity off by phi_ddot dt / 2).
    f[0] = 3.0 * f[1] - 3.0 * f[2] + f[3]
    mid = CubicSpline(t, f)(0.5 * (t[:-1] + t[1:]))
    r, g = rig.r_s, GRAVITY_MPS2
    n = t.size
    y = np.empty((n, 2))
    y[0] = rel.phi0, 0.0
    for k in range(n - 1):
        h = t[k + 1] - t[k]
        p, o = y[k]
        a1 = -(f[k] + g * math.sin(p)) / r
        p2, o2 = p + 0.5 * h * o, o + 0.5 * h * a1
        a2 = -(mid[k] + g * math.sin(p2)) / r
        p3, o3 = p + 0.5 * h * o2, o + 0.5 * h * a2
        a3 = -(mid[k] + g * math.sin(p3)) / r
        p4, o4 = p + h * o3, o + h * a3
        a4 = -(f[k + 1] + g * math.sin(p4)) / r
        y[k + 1] = (p + h * (o + 2 * o2 + 2 * o3 + o4) / 6.0,
                    o + h * (a1 + 2 * a2 + 2 * a3 + a4) / 6.0)
    al = -(f + g * np.sin(y[:, 0])) / r
    return t, y[:, 0], y[:, 1], al


def paper_method(swing: Swing, rig: RigParams, rel: Release,
                 window: float = NEAR_VERTICAL_RAD) -> Estimate:
    """Least squares near the vertical on the integrated motion (module docstring)."""
    t, phi, om, al = integrate_swing(swing, rig, rel)
    moving = np.abs(om) > 1e-3 * np.abs(om).max()
    near = (np.abs(phi) <= window) & moving
    n = int(near.sum())
    turns = int(np.count_nonzero(np.diff(np.sign(om[moving])) != 0))
    if n < 10:
        nan = math.nan
        return Estimate('paper: least squares near the vertical on integrated acceleration',
                        nan, nan, (nan, nan), (nan, nan), n, nan, nan,
                        [f'only {n} samples within {window:g} rad of the vertical on the '
                         'integrated angle: the paper method has nothing to fit (too much '
                         'noise, or no swing through the vertical)'],
                        {'window_rad': window, 'residual_unit': 'N m'})
    A = np.column_stack([-om[near], -np.sign(om[near]) * rig.N_W])
    b = rig.J * al[near]
    x, *_ = np.linalg.lstsq(A, b, rcond=None)
    res = b - A @ x
    dof = max(n - 2, 1)
    cov = float(res @ res) / dof * np.linalg.inv(A.T @ A)
    sd = np.sqrt(np.diag(cov))
    est = Estimate('paper: least squares near the vertical on integrated acceleration',
                   float(x[0]), float(x[1]), _interval(x[0], sd[0]), _interval(x[1], sd[1]),
                   n, float(math.sqrt(np.mean(res ** 2))), float(cov[0, 1] / (sd[0] * sd[1])),
                   extra={'window_rad': window, 'residual_unit': 'N m'}, covariance=cov)
    _judge(est, turns)
    return est


class _DecayModel:
    """Accelerometer readings of the rig model at the record's times, for the fit.

    The held stretch before the release (up to ``HELD_S``) is part of the fit: it reads
    the release angle through gravity alone, so it pins phi_0, which would otherwise trade
    off against the friction.
    """

    def __init__(self, swing: Swing, rig: RigParams, rel: Release, t_end: float):
        self.rig = rig
        i = np.arange(swing.t.size)
        keep = (i >= rel.index) & (swing.t <= t_end)
        self.t = swing.t[keep]
        start = rel.index - rel.lag
        held = (i < start) & (swing.t >= swing.t[max(start - 1, 0)] - HELD_S)
        self.n_held = int(held.sum())
        self.meas = np.concatenate([swing.accel[held][:, [0, 2]],
                                    swing.accel[keep][:, [0, 2]]])
        self.t_before = swing.t[start - 1] if start > 0 else self.t[0] - (
            self.t[1] - self.t[0])

    def values(self, x) -> tuple[float, float, float, float]:
        """(c_A, mu_theta, phi_0, t_release) of the unknowns x of the fit.

        x = (c_A, mu_theta, phi_0, v), with |c_A| and |mu_theta| used: the friction stays
        positive and the solver may pass through zero and back (a logarithm would trap it
        at zero, where its slope vanishes); the release time t_before + (t_first -
        t_before) (1 + tanh v) / 2 stays between the last held sample and the first moving
        one, with no bounds for the solver.
        """
        w = 0.5 * (1.0 + math.tanh(x[3]))
        # a trial step of the solver may go far: keep c_A, mu_theta inside their ranges
        return (min(abs(x[0]), 100.0), min(abs(x[1]), 1.0), float(x[2]),
                self.t_before + (self.t[0] - self.t_before) * w)

    def readings(self, x) -> tuple[np.ndarray, RigSimulator]:
        c_A, mu, phi0, t_rel = self.values(x)
        sim = RigSimulator(self.rig.replace(c_A=c_A, mu_theta=mu,
                                            release_angle=min(max(phi0, 1e-6), 3.0)),
                           t0=t_rel)
        held = np.empty((self.n_held, 2))
        held[:, 0], held[:, 1] = -GRAVITY_MPS2 * math.sin(phi0), GRAVITY_MPS2 * math.cos(phi0)
        sim.release()
        return np.concatenate([held, sim.advance(self.t).accel[:, [0, 2]]]), sim

    def residual(self, x) -> np.ndarray:
        return (self.readings(x)[0] - self.meas).ravel()


def free_decay_fit(swing: Swing, rig: RigParams, rel: Release,
                   start: tuple[float, float] | None = None) -> Estimate:
    """Fit the rig model to the whole free decay (module docstring)."""
    c0, mu0 = start if start is not None else (rig.c_A, rig.mu_theta)
    t_stop = min(swing.t[rel.end - 1] + TAIL_AFTER_REST_S, swing.t[-1])
    x = np.array([max(c0, 1e-6), max(mu0, 1e-7), rel.phi0, 0.0])
    # Levenberg-Marquardt (MINPACK) on unknowns without bounds (_DecayModel.values):
    # on these 20,000-row problems a fraction of the cost of a bounded method.
    scale = np.array([max(c0, 1e-3), max(mu0, 1e-4), 0.01, 1.0])
    opts = dict(diff_step=1e-7, method='lm', xtol=1e-12, ftol=1e-12, gtol=1e-12,
                max_nfev=400)

    def fit(model, x, free):
        """Least squares over the unknowns ``free`` (a slice), the others held at x."""
        def residual(y):
            z = x.copy()
            z[free] = y
            return model.residual(z)
        sol = least_squares(residual, x[free], x_scale=scale[free], **opts)
        z = x.copy()
        z[free] = sol.x
        return z, sol
    # Continuation over the record: a fit of the first second, then of twice as much,
    # each from the last solution, up to the whole swing. A fit of the whole record from a
    # distant start can lock onto a swing or two of phase slip (a local minimum); over
    # one second the phase cannot slip, and each doubling starts close enough.
    span = FIRST_WINDOW_S
    t_last = float(swing.t[-1])
    t_first = float(swing.t[rel.index])
    while True:
        t_end = min(t_first + span, t_stop)
        model = _DecayModel(swing, rig, rel, t_end)
        x, sol = fit(model, x, slice(0, 4))
        if t_end >= t_stop:
            # the end of motion seen in the data can be early when noise hides the last,
            # small swings: go on to where the fitted pendulum stops, plus the tail
            _, sim = model.readings(x)
            want = t_last if sim.t_rest is None else min(sim.t_rest + TAIL_AFTER_REST_S,
                                                         t_last)
            if want <= t_stop + 1e-9:
                break
            t_stop = want
        span *= 2.0
    # The cost is smooth only between changes of the number of reversals: when noise
    # hides the last, small swings, a fit can settle on one reversal too few or too many.
    # Restarts across that (more and less Coulomb friction, along the correlation of the
    # two) keep the best of the local minima.
    for fc, fm in RESTARTS:
        y, other = fit(model, x * [fc, fm, 1.0, 1.0], slice(0, 4))
        if other.cost < sol.cost:
            x, sol = y, other
    c_A, mu, phi0, t_rel = model.values(x)
    _, sim = model.readings(x)
    res = sol.fun
    n = res.size
    Jm = sol.jac
    dof = max(n - 4, 1)
    s2 = float(res @ res) / dof
    # a release time at its limit (exact records: tanh saturates) has a zero column
    free = np.linalg.norm(Jm, axis=0) > 0.0
    cov = np.zeros((4, 4))
    try:
        cov[np.ix_(free, free)] = s2 * np.linalg.inv(Jm[:, free].T @ Jm[:, free])
    except np.linalg.LinAlgError:
        cov[:] = np.inf
    sd = np.sqrt(np.abs(np.diag(cov)))
    corr = float(cov[0, 1] / (sd[0] * sd[1])) if sd[0] * sd[1] > 0 else math.nan
    est = Estimate('free-decay fit of the rig model (R1), (R2), both accelerometer axes',
                   c_A, mu, _interval(c_A, sd[0]), _interval(mu, sd[1]),
                   int(model.t.size + model.n_held),
                   float(math.sqrt(np.mean(res ** 2))), corr,
                   extra={'release_angle_rad': phi0, 'release_time_s': t_rel,
                          'turns': sim.turns, 'rest_time_s': sim.t_rest,
                          'residual_unit': 'm/s^2'},
                   covariance=cov[:2, :2].copy())
    if sim.t_rest is None:
        est.warnings.append('the fitted swing has not died out by the end of the record')
    _judge(est, sim.turns)
    return est


def identify(swing: Swing, rig: RigParams, window: float = NEAR_VERTICAL_RAD
             ) -> tuple[Estimate, Estimate]:
    """(free-decay fit, paper's method) for a recorded swing on the rig ``rig``."""
    rel = find_release(swing, rig)
    if abs(rel.phi0) < 1e-3:
        raise RecordError(f'{swing.source}: released at {rel.phi0:.4g} rad, too close to '
                          'the vertical for a swing')
    paper = paper_method(swing, rig, rel, window)
    ok = paper.c_A > 0 and paper.mu_theta > 0 and not paper.warnings
    best = free_decay_fit(swing, rig, rel, (paper.c_A, paper.mu_theta) if ok else None)
    return best, paper
